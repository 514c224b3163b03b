"""Every skip in the test suite says what enables the test: an install script
(``.ci/install-*.sh``), an extra or package (``pip install``), a system package
(``apt-get``), or the hardware or platform it needs; and docs/index.md lists each of them."""

from __future__ import annotations

import ast
import re
from pathlib import Path

TESTS = Path(__file__).resolve().parent
INDEX = TESTS.parent / "docs" / "index.md"
ENABLERS = re.compile(
    r"\.ci/install-[a-z]+\.sh|pip install|apt-get|x86-64|AVX2|CPU|Linux only|git checkout"
)


def _message(node: ast.Call) -> ast.expr | None:
    name = node.func.attr if isinstance(node.func, ast.Attribute) else ""
    for kw in node.keywords:
        if kw.arg == "reason":
            return kw.value
    if name == "skip" and node.args:
        return node.args[0]
    return None


def _text(expr: ast.expr, constants: dict[str, str]) -> str | None:
    """The literal text of a message (f-string parts joined), None when not literal."""
    if isinstance(expr, ast.Constant) and isinstance(expr.value, str):
        return expr.value
    if isinstance(expr, ast.JoinedStr):
        return "".join(_text(v, constants) or "{}" for v in expr.values)
    if isinstance(expr, ast.FormattedValue):
        return None
    if isinstance(expr, ast.Name):
        return constants.get(expr.id)
    if isinstance(expr, ast.BinOp):
        return (_text(expr.left, constants) or "") + (_text(expr.right, constants) or "")
    return None


def _skips() -> list[tuple[str, int, str | None]]:
    out = []
    for path in sorted(TESTS.glob("*.py")):
        tree = ast.parse(path.read_text())
        constants = {
            t.id: n.value.value
            for n in tree.body
            if isinstance(n, ast.Assign) and isinstance(n.value, ast.Constant)
            for t in n.targets
            if isinstance(t, ast.Name) and isinstance(n.value.value, str)
        }
        for node in ast.walk(tree):
            if not isinstance(node, ast.Call) or not isinstance(node.func, ast.Attribute):
                continue
            if node.func.attr not in ("skip", "importorskip", "skipif"):
                continue
            if not (isinstance(node.func.value, ast.Name) and node.func.value.id == "pytest"):
                if not (
                    isinstance(node.func.value, ast.Attribute) and node.func.value.attr == "mark"
                ):
                    continue
            message = _message(node)
            text = None if message is None else _text(message, constants)
            if text is None and message is not None:  # a wrapper's variable: its function
                func = next(
                    f
                    for f in ast.walk(tree)
                    if isinstance(f, ast.FunctionDef) and f.lineno <= node.lineno <= f.end_lineno  # type: ignore[operator]
                )
                text = ast.get_source_segment(path.read_text(), func) or ""
            out.append((path.name, node.lineno, text))
    return out


def test_every_skip_names_what_enables_it() -> None:
    skips = _skips()
    assert len(skips) >= 15, skips
    bare = [(f, line) for f, line, text in skips if text is None or not ENABLERS.search(text)]
    assert not bare, f"skips that do not say what enables them: {bare}"


def test_docs_index_lists_the_skipping_test_files() -> None:
    index = INDEX.read_text()
    section = index.split("## Tests that skip", 1)
    assert len(section) == 2, "docs/index.md has no 'Tests that skip' section"
    for name in sorted({f for f, _, _ in _skips()} - {"test_skip_messages.py"}):
        assert f"`{name}`" in section[1], f"docs/index.md does not list {name}"
