"""The CLI's fixed start-up: a subcommand imports only what it uses.

``roughcharge --help`` lists every subcommand without importing any of them; a subcommand
imports its own module only (``build-table`` never loads the web stack or the plotting
library). Import sets are checked in a fresh interpreter, not timed (speed lives in
benchmarks/).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from roughcharge.service import cli
from roughcharge.service.pipeline.spec import PAPER_CASE_SPEC

HEAVY = ("scipy", "pydantic", "pydantic_settings", "fastapi", "uvicorn", "matplotlib", "numba")


def _modules_after(argv: list[str]) -> set[str]:
    """Top-level module names loaded by ``roughcharge ARGV`` (exit status 0 expected)."""
    code = (
        "import json, sys\n"
        "from roughcharge.service.cli import main\n"
        "try:\n"
        f"    status = main({argv!r})\n"
        "except SystemExit as exc:\n"
        "    status = exc.code\n"
        "sys.stdout.flush()\n"
        "sys.stderr.write(json.dumps([status, sorted({m.split('.')[0] for m in sys.modules})]))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    status, modules = json.loads(out.stderr.strip().splitlines()[-1])
    assert status in (0, None), out.stderr
    return set(modules)


def test_top_level_help_imports_no_subcommand() -> None:
    loaded = _modules_after(["--help"])
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))


@pytest.mark.parametrize(
    "command, never",
    [
        ("build-table", ("fastapi", "uvicorn", "matplotlib", "pydantic_settings", "dask")),
        ("table", ("fastapi", "uvicorn", "matplotlib", "pydantic_settings")),
        ("impact", ("fastapi", "uvicorn", "matplotlib", "pydantic_settings")),
        ("serve", ("matplotlib", "scipy")),
    ],
)
def test_a_subcommand_imports_only_what_it_uses(command: str, never: tuple[str, ...]) -> None:
    loaded = _modules_after([command, "--help"])
    assert not loaded & set(never), sorted(loaded & set(never))


def test_the_listed_help_is_each_modules_own() -> None:
    """``roughcharge --help`` shows SUMMARIES; each module registers the same line."""
    full = cli.build_parser()  # every subcommand imported and registered
    sub = next(a for a in full._actions if a.dest == "command")
    helps = {c.dest: c.help for c in sub._choices_actions}  # type: ignore[attr-defined]
    assert helps == cli.SUMMARIES


def test_python_dash_m_runs_the_cli() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "roughcharge.service.cli", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert out.returncode == 0 and "build-table" in out.stdout, out.stderr


def test_a_bad_kernel_selection_is_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps(PAPER_CASE_SPEC), encoding="utf-8")
    monkeypatch.setenv("ROUGHCHARGE_KERNELS", "bogus")
    assert cli.main(["build-table", str(spec), "-o", str(tmp_path / "t.npz"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ROUGHCHARGE_KERNELS" in err[0], err
