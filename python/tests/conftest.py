"""Shared fixtures: the repository, the `idrag` binary the numbers are compared with,
and a scratch directory."""

import json
import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def idrag_binary() -> str:
    """The command line built from the same sources: $IDRAG_BIN (the Rust test that
    runs this suite sets it), else target/release/idrag."""
    exe = os.environ.get("IDRAG_BIN") or str(REPO / "target" / "release" / "idrag")
    if not Path(exe).is_file():
        pytest.fail(f"no idrag binary at {exe}: build it (cargo build --release) or set IDRAG_BIN")
    return exe


@pytest.fixture(scope="session")
def cli():
    """Runs `idrag ARGS` in the repository; returns stdout (fails on an error)."""
    exe = idrag_binary()

    def run(*args: str) -> str:
        p = subprocess.run([exe, *map(str, args)], cwd=REPO, capture_output=True, text=True)
        assert p.returncode == 0, f"idrag {' '.join(map(str, args))}: {p.stderr}"
        return p.stdout

    run.json = lambda *args: json.loads(run(*args))
    return run


@pytest.fixture(autouse=True)
def in_repo(monkeypatch):
    """Relative paths (checkpoints/tables) as the README uses them."""
    monkeypatch.chdir(REPO)
