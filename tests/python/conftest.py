"""Shared fixtures: one simulated learning log and one model trained on it (per session)."""
import numpy as np
import pytest

from ubot import experiment, learn, runlog
from ubot.sim import RollingUbotEnv


def simulate_learning(n_idle=100, n_learn=1800, f_hz=10.0, seed=0, rig=None, f_values=None):
    env = RollingUbotEnv(model_mismatch=True, rig=rig)
    learn_part = (experiment.learn_schedule_multi_f(n_learn, f_values) if f_values is not None
                  else experiment.learn_schedule(n_learn, f_hz, 3))
    sched = experiment.concat(experiment.idle_schedule(n_idle), learn_part)
    return env, experiment.rollout(env, sched, seed=seed)


@pytest.fixture(scope="session")
def learning_run():
    env, log = simulate_learning()
    return env, log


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
def log_file(tmp_path_factory, learning_run):
    path = tmp_path_factory.mktemp("log") / "learn.csv"
    runlog.write(path, learning_run[1])
    return path
