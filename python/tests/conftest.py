"""Shared helpers: the `peghole` CLI binary the numpy API is compared against."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any, List

import pytest

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / "tests" / "data"


def _find_cli() -> Path:
    """PEGHOLE_BIN, else the checkout's cargo build (CARGO_TARGET_DIR or target/), else PATH."""
    explicit = os.environ.get("PEGHOLE_BIN")
    if explicit:
        return Path(explicit)
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    for profile in ("debug", "release"):
        candidate = target / profile / "peghole"
        if candidate.exists():
            return candidate
    found = shutil.which("peghole")
    if found:
        return Path(found)
    raise RuntimeError(
        "no peghole CLI binary: run `cargo build` in the checkout or set PEGHOLE_BIN "
        "(the comparison tests need it and fail rather than skip)"
    )


@pytest.fixture(scope="session")
def cli():
    """Runs the CLI with arguments; returns (exit code, stdout)."""
    binary = _find_cli()

    def run(*args: str, check: bool = True, timeout: float = 600) -> subprocess.CompletedProcess:
        done = subprocess.run([str(binary), *args], capture_output=True, text=True, timeout=timeout)
        if check and done.returncode not in (0, 2):
            raise AssertionError(f"peghole {' '.join(args)} exited {done.returncode}: {done.stderr}")
        return done

    return run


def cli_json(cli: Any, *args: str) -> Any:
    return json.loads(cli(*args).stdout)
