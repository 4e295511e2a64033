"""Shared fixtures: the repository root and the `psac` binary the trajectories are compared
with (PSAC_BIN, else target/debug/psac under CARGO_TARGET_DIR or the repository)."""

import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def psac_bin():
    explicit = os.environ.get("PSAC_BIN")
    if explicit:
        return pathlib.Path(explicit)
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    if not target.is_absolute():
        target = ROOT / target
    return target / "debug" / "psac"


@pytest.fixture(scope="session")
def root():
    return ROOT


@pytest.fixture(scope="session")
def psac_cli():
    exe = psac_bin()
    if "PSAC_BIN" not in os.environ:
        # The binary of this checkout, built (or found up to date) with the build the
        # extension shares.
        build = subprocess.run(["cargo", "build", "--bin", "psac"], cwd=ROOT, capture_output=True, text=True)
        assert build.returncode == 0, f"cargo build --bin psac: {build.stderr[-3000:]}"
    assert exe.is_file(), f"{exe}: the psac binary the Python env is compared with (or set PSAC_BIN)"

    def run(*args, check=True):
        out = subprocess.run([str(exe), *map(str, args)], cwd=ROOT, capture_output=True, text=True)
        if check:
            assert out.returncode == 0, f"psac {' '.join(map(str, args))}: {out.stderr}"
        return out

    return run


@pytest.fixture
def seed():
    """A fresh seed per run (PSAC_TEST_SEED pins it), printed on failure."""
    s = int(os.environ.get("PSAC_TEST_SEED", int.from_bytes(os.urandom(4), "little")))
    print(f"PSAC_TEST_SEED={s}")
    return s
