"""Shared fixtures of the vision tests: the real workbooks (skipped when absent)."""
import os
from pathlib import Path

import pytest


def shared_real_dir() -> Path:
    env = os.environ.get("UBOT_SHARED_DATA")
    if env:
        p = Path(env)
        return p / "real" if (p / "real").is_dir() else p
    return Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real"


SWEEP = "sphere20um_sweep_4bots.xlsx"
F12 = "sphere20um_f12_1bot.xlsx"


def real_file(name: str) -> Path:
    p = shared_real_dir() / name
    if not p.is_file():
        pytest.skip(f"real recording {p} not present (set UBOT_SHARED_DATA)")
    return p


@pytest.fixture(scope="session")
def sweep_results():
    from ubot import recordings

    return recordings.import_workbook(real_file(SWEEP))


@pytest.fixture(scope="session")
def f12_results():
    from ubot import recordings

    return recordings.import_workbook(real_file(F12))


@pytest.fixture(scope="session")
def real_path():
    """Callable: name of a real workbook -> its path (skips the test when absent)."""
    return real_file
