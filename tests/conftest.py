"""Fixtures shared by every suite: a simulated learning log and a model trained on it (per
session), and the lab's real recordings in ../shared/data (tests skip when absent)."""
import os
from pathlib import Path

import pytest

from ubot import learn
from ubot.experiment.schedules import simulate_learning as _simulate_learning
from ubot.io import runlog
from ubot.sim import RollingUbotEnv


def simulate(n_idle=100, n_learn=1800, f_hz=10.0, seed=0, rig=None, f_values=None):
    """(env, log): the paper's idle + learning protocol on a mismatched simulated rig."""
    env = RollingUbotEnv(model_mismatch=True, rig=rig)
    return env, _simulate_learning(env, n_idle, n_learn, f_hz, 3, f_values, seed)


@pytest.fixture(scope="session")
def simulate_learning():
    """Callable: ``simulate_learning(n_idle=, n_learn=, f_hz=, seed=, rig=, f_values=)`` → (env, log)."""
    return simulate


@pytest.fixture(scope="session")
def learning_run():
    return simulate()


@pytest.fixture(scope="session")
def trained(learning_run):
    env, log = learning_run
    return env, log, learn.fit_from_log(log)


@pytest.fixture(scope="session")
def model_file(tmp_path_factory, trained):
    path = tmp_path_factory.mktemp("model") / "model.json"
    trained[2].save(path)
    return path


@pytest.fixture(scope="session")
def paper_model_file(tmp_path_factory, learning_run):
    """A small model of the paper's learner (file version 1), for tests that need one to read."""
    path = tmp_path_factory.mktemp("paper_model") / "model_v1.json"
    learn.fit_from_log(learning_run[1], learner="paper", hyperparameter_points=100, max_points=300).save(path)
    return path


@pytest.fixture(scope="session")
def log_file(tmp_path_factory, learning_run):
    path = tmp_path_factory.mktemp("log") / "learn.csv"
    runlog.write(path, learning_run[1])
    return path


# ------------------------------------------------------------------ real recordings

def shared_data_dir() -> Path:
    """``$UBOT_SHARED_DATA``, else ``../shared/data`` beside the checkout."""
    env = os.environ.get("UBOT_SHARED_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[2] / "shared" / "data"


def real_file(name: str) -> Path:
    base = shared_data_dir()
    p = base / "real" / name if (base / "real").is_dir() else base / name
    if not p.is_file():
        pytest.skip(f"real recording {p} not present (set UBOT_SHARED_DATA)")
    return p


SWEEP = "sphere20um_sweep_4bots.xlsx"
F12 = "sphere20um_f12_1bot.xlsx"


@pytest.fixture(scope="session")
def real_path():
    """Callable: name of a real recording (e.g. ``video/rolling_ras_10hz.mp4``) -> its path
    (skips the test when absent)."""
    return real_file


@pytest.fixture(scope="session")
def sweep_results():
    from ubot.vision import recordings

    return recordings.import_workbook(real_file(SWEEP))


@pytest.fixture(scope="session")
def f12_results():
    from ubot.vision import recordings

    return recordings.import_workbook(real_file(F12))
