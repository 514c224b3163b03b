"""The ``roughcharge`` command line. One module per subcommand, each with ``register(sub)``.

Every subcommand's ``run(args)`` returns an exit status. Invalid input exits with 2 and a
one-line message naming the bad option; never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from roughcharge.core.exceptions import RoughChargeError

SUBCOMMANDS = (
    "impact",
    "analyze",
    "build_table",
    "table",
    "serve",
    "reproduce",
    "validate_bem",
)


class UsageError(Exception):
    """Bad command-line input (exit status 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every available subcommand registered."""
    parser = _Parser(prog="roughcharge", description=__doc__.splitlines()[0] if __doc__ else None)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"{__name__}.{name}":
                continue
            raise
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``roughcharge`` console script."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        status: int = args.func(args)
    except UsageError as exc:
        print(f"roughcharge: error: {exc}", file=sys.stderr)
        return 2
    except RoughChargeError as exc:
        print(f"roughcharge: error: {exc}", file=sys.stderr)
        return 2
    except RecursionError:  # input nested too deeply for any parser: still one line
        print("roughcharge: error: input nested too deeply", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return status


if __name__ == "__main__":
    sys.exit(main())
