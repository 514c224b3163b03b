"""Package metadata is the one source of the version, and the packages ship ``py.typed``."""

from __future__ import annotations

import importlib.metadata
import importlib.resources
import tomllib
from pathlib import Path

import pytest
from roughcharge.clients.python import roughcharge_client

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def test_client_version_is_the_package_metadata() -> None:
    assert roughcharge_client.__version__ == importlib.metadata.version("roughcharge")
    assert roughcharge_client.__version__ == PYPROJECT["project"]["version"]


def test_copied_client_reports_an_unknown_version(monkeypatch: pytest.MonkeyPatch) -> None:
    """Outside an installation the metadata is missing: the version says so, it is not made up."""

    def missing(name: str) -> str:
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "version", missing)
    assert roughcharge_client._package_version() == "unknown"


@pytest.mark.parametrize(
    "package", ["roughcharge.core", "roughcharge.service", "roughcharge.clients"]
)
def test_packages_ship_py_typed(package: str) -> None:
    assert importlib.resources.files(package).joinpath("py.typed").is_file()
    data = PYPROJECT["tool"]["setuptools"]["package-data"]
    assert "py.typed" in data["*"]  # copied into wheels and sdists with every package
