"""Text that can be echoed: every string of a request must be encodable as UTF-8.

JSON allows ``\\ud800`` (a lone UTF-16 surrogate) inside a string; Python decodes it into a
``str`` that cannot be encoded as UTF-8, so a name or key holding one would make every
later answer that echoes it fail. :func:`check_text` is the one check, applied to request
bodies by the service middleware and to table specs by
:func:`roughcharge.service.pipeline.spec.validate_spec` (the CLI's path); :func:`printable`
renders such a string for an error message (the surrogate as a ``\\udXXX`` escape).
"""

from __future__ import annotations

import re
from typing import Any

from roughcharge.core.exceptions import ParameterError

__all__ = ["check_text", "find_lone_surrogate", "printable"]

_SURROGATE = re.compile("[\ud800-\udfff]")
"""A code point of the surrogate range: after JSON decoding only a lone one can remain
(a valid pair such as ``\\ud83d\\ude00`` decodes into one astral character)."""


def printable(text: str) -> str:
    """``text`` with lone surrogates written as ``\\udXXX`` escapes (encodable as UTF-8)."""
    if _SURROGATE.search(text) is None:
        return text
    return text.encode("utf-8", "backslashreplace").decode("utf-8")


def find_lone_surrogate(doc: Any, root: str = "") -> tuple[str, int | None] | None:
    """Where ``doc`` (parsed JSON) first holds a key or string with a lone surrogate.

    Parameters
    ----------
    doc : Any
        A parsed JSON value (dicts, lists, strings, numbers).
    root : str, optional
        Field path of ``doc`` itself (``""`` for the body).

    Returns
    -------
    tuple of (str, int or None) or None
        The dotted field path (a bad key is named printably as the last component) and the
        list index when the string is a list element; ``None`` when every string is clean.
    """
    stack: list[tuple[Any, str, int | None]] = [(doc, root, None)]
    while stack:
        value, path, index = stack.pop()
        if isinstance(value, str):
            if _SURROGATE.search(value) is not None:
                return path or "body", index
        elif isinstance(value, dict):
            for key, item in value.items():
                sub = f"{path}.{key}" if path else str(key)
                if isinstance(key, str) and _SURROGATE.search(key) is not None:
                    return printable(sub), None
                stack.append((item, sub, None))
        elif isinstance(value, list | tuple):
            for i, item in enumerate(value):
                if isinstance(item, str | dict | list | tuple):
                    if isinstance(item, str):
                        stack.append((item, path, i))
                    else:
                        stack.append((item, f"{path}.{i}" if path else str(i), None))
    return None


def check_text(doc: Any, root: str = "") -> None:
    """Raise :class:`ParameterError` naming the field if ``doc`` holds a lone surrogate.

    Raises
    ------
    ParameterError
        ``parameter`` the field path (see :func:`find_lone_surrogate`).
    """
    where = find_lone_surrogate(doc, root)
    if where is not None:
        field, index = where
        raise ParameterError(
            field, "must be valid Unicode text (a lone UTF-16 surrogate is not)", index
        )
