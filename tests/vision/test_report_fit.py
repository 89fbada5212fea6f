"""report-fit: held-out comparison of the learned and the parametric model."""
import numpy as np
import pytest

from ubot import cli
from ubot.io import runlog
from ubot.learn.options import PaperOptions
from ubot.learn import heldout
from ubot.vision import recordings

# Speed settings for tests only: the paper's learner with fewer points for the GP's
# hyperparameter search and conditioning (the structured learner's fit of the 4-bot sweep
# takes minutes per robot here; its held-out checks are in tests/python/test_learn*.py).
# The CLI uses ubot.learn's defaults.
FAST = dict(options=PaperOptions(hyperparameter_points=120, max_points=600))


def _synthetic_log(path, seed=0, n=1500, dt=0.04):
    """A bot whose speed and heading depend on alpha in a way the parametric model misses."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    f = np.where(t < 6.0, 0.0, 10.0)
    alpha = np.where(f > 0, np.angle(np.exp(1j * 0.35 * t)), 0.0)  # slow sweep around the circle
    a0 = 3.0 * (1 + 0.4 * np.cos(alpha))  # speed depends on heading
    head = alpha + 0.3 * np.sin(2 * alpha)  # heading error
    v = a0[:, None] * f[:, None] * np.column_stack([np.cos(head), np.sin(head)]) + [2.0, -1.0]
    p = np.vstack([[0.0, 0.0], np.cumsum(v[:-1] * dt, axis=0)]) + rng.normal(0, 0.05, (n, 2))
    log = runlog.from_columns(t=t, x=p[:, 0], y=p[:, 1], alpha=alpha, f=f, gamma=np.full(n, 1.5708),
                              phase=np.where(f > 0, "learn", "idle").astype(object))
    runlog.write(path, log)
    return log


def test_split_masks():
    t = np.arange(0, 12, 0.5)
    m = heldout.heldout_split(t, 2)
    # 2 s blocks [0,2), [2,4), ...: fold 2 holds out blocks 2 and 5.
    assert np.array_equal(t[m], [4.0, 4.5, 5.0, 5.5, 10.0, 10.5, 11.0, 11.5])
    folds = [heldout.heldout_split(t, k) for k in range(3)]
    assert np.array_equal(sum(f.astype(int) for f in folds), np.ones(len(t)))  # each row held out once


def test_learned_beats_parametric_on_synthetic_mismatch(tmp_path, capsys):
    path = tmp_path / "log.csv"
    _synthetic_log(path)
    (rep,) = heldout.report_fit(recordings.load_logs(path), **FAST)
    assert rep["n"] > 300
    assert rep["learned"] < 0.5 * rep["parametric"]
    out = heldout.format_report([rep])
    assert "pooled commanded rows" in out and "median |v_pred - v_meas|" in out


def test_side_by_side_fits_give_the_same_report(tmp_path):
    logs = [("a", _synthetic_log(tmp_path / "a.csv", seed=0)), ("b", _synthetic_log(tmp_path / "b.csv", seed=1))]
    seen = []

    class Bar:
        def update(self, n=1):
            seen.append(n)

    one = heldout.report_fit(logs, **FAST)
    two = heldout.report_fit(logs, jobs=2, bar=Bar(), **FAST)
    assert len(seen) == 6
    assert [r["name"] for r in two] == ["a", "b"]
    for r1, r2 in zip(one, two):  # the same to rounding (BLAS may sum in another order in a worker)
        for f1, f2 in zip(r1["folds"], r2["folds"]):
            f1, f2 = dict(f1), dict(f2)
            assert f1.pop("drift_hat_um_s") == pytest.approx(f2.pop("drift_hat_um_s"), rel=1e-9)
            assert f1 == pytest.approx(f2, rel=1e-9)
        assert (r1["learned"], r1["parametric"]) == pytest.approx((r2["learned"], r2["parametric"]), rel=1e-9)
        assert r1["n"] == r2["n"]
    assert one[0]["learned"] != one[1]["learned"]  # the two logs' reports are not swapped


def test_report_fit_bad_jobs_one_line(tmp_path, capsys):
    path = tmp_path / "log.csv"
    _synthetic_log(path, n=400)
    with pytest.raises(SystemExit) as e:
        cli.main(["report-fit", str(path), "--jobs", "0"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--jobs" in err[0] and "1 or more" in err[0]


def test_report_fit_bad_input_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y\n0,1,2\n")
    assert cli.main(["report-fit", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.csv" in err[0] and "missing column" in err[0]


def test_real_f12_learned_below_parametric(real_path):
    (rep,) = heldout.report_fit(recordings.load_logs(real_path("sphere20um_f12_1bot.xlsx")), **FAST)
    assert rep["n"] > 700
    assert rep["learned"] < rep["parametric"]


def test_real_sweep_every_robot_learned_below_parametric(sweep_results):
    for r in sweep_results:
        out = heldout.fit_heldout(r.log, fold=2, **FAST)
        el, ep = np.median(out["learn"]["err_learned"]), np.median(out["learn"]["err_parametric"])
        assert out["learn"]["n"] > 1000
        assert el < ep, f"robot {r.robot}: learned {el:.2f} >= parametric {ep:.2f} um/s"
