"""Per-solve latency of the heading problem (eq. 14), one table from one run.

(a) the Python reference that lab code runs today: scikit-learn ``predict`` (one GP per
    axis) inside ``scipy.optimize.minimize_scalar`` over [−π, π];
(b) the C++ core, exact GP sums; (c) the C++ core, Fourier fast path.
Same model for all three, trained on the simulator's learning sweep with N points.
Also: model file size, load + solver build time, fast-path error, and ratios.

    .venv/bin/python bench/bench_solve.py [--sizes 100 500 1800 5000] [--python-solves 30]
"""
from __future__ import annotations

import argparse
import math
import os
import tempfile
import time

import numpy as np
from scipy.optimize import minimize_scalar


from ubot import _core, control, learn
from ubot.experiment.schedules import simulate_learning
from ubot.learn.estimator import MismatchGP
from ubot.sim import RollingUbotEnv


def python_reference_solver(model, gp_x, gp_y, f_hz):
    fmap = model.features

    def solve(vd):
        def j(a):
            x = fmap(np.array([a]), f_hz)
            mx = gp_x.predict(x)[0]
            my = gp_y.predict(x)[0]
            vx = model.a0_hat_um * f_hz * math.cos(a) + model.drift_hat_um_s[0] + mx
            vy = model.a0_hat_um * f_hz * math.sin(a) + model.drift_hat_um_s[1] + my
            return (vx - vd[0]) ** 2 + (vy - vd[1]) ** 2

        return minimize_scalar(j, bounds=(-math.pi, math.pi), method="bounded").x

    return solve


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 500, 1800, 5000])
    ap.add_argument("--python-solves", type=int, default=30)
    ap.add_argument("--core-solves", type=int, default=20000)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    rows = []
    for n in args.sizes:
        env = RollingUbotEnv(model_mismatch=True)
        log = simulate_learning(env, learn_steps=n, seed=1)
        est_kw = dict(max_points=None, hyperparameter_points=min(n, 600))
        data = learn.prepare_training(log)
        fmap = learn.FeatureMap()
        est = MismatchGP(**est_kw).fit(fmap(data.alpha_rad), data.v_error_um_s)
        model = learn.MismatchModel(data.a0_hat_um, data.drift_hat_um_s, math.pi / 2, (10.0, 10.0), fmap, est.axes_)
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "m.json")
            model.save(path)
            size_kb = os.path.getsize(path) / 1024
            t0 = time.perf_counter()
            cm = _core.Model.load(path)
            t_load = time.perf_counter() - t0
        t0 = time.perf_counter()
        exact = _core.HeadingSolver(cm, 10.0, 0.0, _core.HeadingSolver.Path.exact)
        t_build_exact = time.perf_counter() - t0
        t0 = time.perf_counter()
        fast = _core.HeadingSolver(cm, 10.0, 0.0, _core.HeadingSolver.Path.fast)
        t_build_fast = time.perf_counter() - t0

        speed = model.a0_hat_um * 10.0
        r = 1.5 * speed * np.sqrt(rng.uniform(0, 1, args.core_solves))
        th = rng.uniform(-np.pi, np.pi, args.core_solves)
        vd = np.column_stack([r * np.cos(th), r * np.sin(th)])
        t_exact = np.median(exact.time_solves(vd)) * 1e6
        t_fast = np.median(fast.time_solves(vd)) * 1e6

        ref = python_reference_solver(model, est.sklearn_x_, est.sklearn_y_, 10.0)
        ts = []
        for v in vd[: args.python_solves]:
            t0 = time.perf_counter()
            ref(v)
            ts.append(time.perf_counter() - t0)
        t_py = np.median(ts) * 1e6
        # how often the reference lands in a worse basin than the core's global solve
        a_core = exact.solve(vd[: args.python_solves])[0]
        worse = sum(
            control.cost(model, ref(v), v, 10.0)[0] > control.cost(model, a, v, 10.0)[0] * (1 + 1e-6) + 1e-9
            for v, a in zip(vd[: args.python_solves], a_core)
        )
        rows.append((n, size_kb, 1e3 * t_load, 1e3 * t_build_exact, 1e3 * t_build_fast, fast.fourier_terms,
                     fast.fast_mean_error, t_py, t_exact, t_fast, worse, args.python_solves))

    print("\nHeading solve of eq. 14 at f = 10 Hz, median per solve (this machine, one run)\n")
    hdr = ("N", "file kB", "load ms", "build exact ms", "build fast ms", "terms", "fast err µm/s",
           "(a) sklearn+scipy µs", "(b) C++ exact µs", "(c) C++ fast µs", "a/b", "a/c", "(a) wrong basin")
    print(" | ".join(hdr))
    print(" | ".join("---" for _ in hdr))
    for (n, kb, tl, tbe, tbf, terms, err, tp, te, tf, worse, m) in rows:
        print(f"{n} | {kb:.0f} | {tl:.1f} | {tbe:.1f} | {tbf:.1f} | {terms} | {err:.1e} | {tp:.0f} | {te:.2f} | {tf:.3f} | "
              f"{tp / te:.0f}× | {tp / tf:.0f}× | {worse}/{m}")


if __name__ == "__main__":
    main()
