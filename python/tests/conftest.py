"""Shared fixtures: the repository, the `formation` binary the tests compare against."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "scenarios"


def _find_cli():
    env = os.environ.get("FORMATION_BIN")
    if env:
        return Path(env)
    candidates = []
    if os.environ.get("CARGO_TARGET_DIR"):
        candidates.append(Path(os.environ["CARGO_TARGET_DIR"]) / "release" / "formation")
    candidates.append(REPO / "target" / "release" / "formation")
    for c in candidates:
        if c.is_file():
            return c
    found = shutil.which("formation")
    return Path(found) if found else None


@pytest.fixture(scope="session")
def cli():
    """Runs the `formation` command line (FORMATION_BIN, else target/release/formation).

    Missing binary: a failure when FORMATION_REQUIRE_CLI is set (CI), else a skip.
    """
    exe = _find_cli()
    if exe is None or not exe.is_file():
        msg = "the formation binary is not built (cargo build --release -p formation-cli, or set FORMATION_BIN)"
        if os.environ.get("FORMATION_REQUIRE_CLI"):
            pytest.fail(msg)
        pytest.skip(msg)

    def run(*args, input=None, check=True):
        p = subprocess.run(
            [str(exe), *map(str, args)],
            input=input,
            capture_output=True,
            text=True,
            cwd=REPO,
            timeout=600,
        )
        if check and p.returncode != 0:
            raise AssertionError(f"formation {' '.join(map(str, args))} exited {p.returncode}: {p.stderr}")
        return p

    return run
