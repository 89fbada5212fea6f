"""``ubot train`` (the structured learner) against scikit-learn's GaussianProcessRegressor:
same kernel (C·RBF on (cos α, sin α) + White), same data (the velocity errors of the same
simulated sweep), 0 restarts for scikit-learn; at N = 1800, 20 000 and 100 000 learning
rows (scikit-learn where its O(N³) fits).  Prints numbers and ratios from this one run;
asserts nothing.  Each fit is timed ``--repeat`` times, interleaved, and the median is
shown with the range: on a shared VM one fit's wall time moves ±30 % between calls.

    python bench/bench_train.py [--threads 1] [--sizes 1800 20000 100000] [--sklearn-max 5000] [--repeat 3]
"""
from __future__ import annotations

import argparse
import time
import warnings


def _log(n_learn: int, seed: int = 0):
    from ubot.experiment.schedules import simulate_learning
    from ubot.sim import RollingUbotEnv

    env = RollingUbotEnv(model_mismatch=True)
    # the paper's sweep rate (3 sweeps per 1800 frames), for as long as asked
    return simulate_learning(env, 100, n_learn, 10.0, max(3, round(3 * n_learn / 1800)), None, seed)


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def _median(xs):
    xs = sorted(xs)
    return xs[len(xs) // 2] if len(xs) % 2 else 0.5 * (xs[len(xs) // 2 - 1] + xs[len(xs) // 2])


def run(sizes=(1800, 20000, 100000), threads: int = 1, sklearn_max: int = 5000, repeat: int = 3,
        say=print) -> dict:
    import numpy as np
    import scipy.linalg  # noqa: F401  (scipy's BLAS loaded before the limit)
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel
    from threadpoolctl import threadpool_limits

    import ubot.learn.learner  # noqa: F401  (imported before timing, as scikit-learn's modules are)
    from ubot.learn import prepare_training
    from ubot.learn.train import fit_from_log

    rows = []
    say(f"BLAS threads: {threads} (threadpoolctl); wall (cpu) seconds, median of {repeat} interleaved fits [range]")
    say(f"{'N learn':>8} {'ubot train':>26} {'(lag, restarts)':>16} {'sklearn GPR 0 restarts':>30} {'ratio':>7}")
    with threadpool_limits(threads):
        for n in sizes:
            log = _log(n)
            data = prepare_training(log) if n <= sklearn_max else None
            ours, theirs = [], []
            for _ in range(repeat):
                model, w, c = _timed(lambda: fit_from_log(log, threads=threads, warn=False))
                ours.append((w, c))
                if data is not None:
                    x = np.column_stack([np.cos(data.alpha_rad), np.sin(data.alpha_rad)])
                    kernel = ConstantKernel(1.0, (1e-3, 1e3)) * RBF(0.5, (1e-2, 1e2)) + WhiteKernel(0.1, (1e-8, 1e1))
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore", ConvergenceWarning)
                        _, sw, sc = _timed(lambda: GaussianProcessRegressor(kernel, normalize_y=True).fit(
                            x, data.v_error_um_s[:, 0]))
                    theirs.append((sw, sc))
            w, c = _median([o[0] for o in ours]), _median([o[1] for o in ours])
            span = f"[{min(o[0] for o in ours):.2f}-{max(o[0] for o in ours):.2f}]"
            sk_w = _median([t[0] for t in theirs]) if theirs else None
            sk_c = _median([t[1] for t in theirs]) if theirs else None
            ratio = f"{sk_w / w:6.1f}x" if sk_w else "      -"
            sk_txt = (f"{sk_w:7.2f} ({sk_c:6.2f}) [{min(t[0] for t in theirs):.1f}-{max(t[0] for t in theirs):.1f}]"
                      if sk_w else "(does not fit)")
            say(f"{n:>8} {w:7.2f} ({c:6.2f}) {span:>11} {model.lag_frames:7.2f} fr, yes {sk_txt:>30} {ratio}")
            rows.append({"n": n, "ubot_wall_s": w, "ubot_cpu_s": c, "sklearn_wall_s": sk_w, "sklearn_cpu_s": sk_c,
                         "ratio": (sk_w / w) if sk_w else None, "evaluations": model.training.get("evaluations"),
                         "ubot_wall_runs_s": [o[0] for o in ours], "sklearn_wall_runs_s": [t[0] for t in theirs]})
    return {"threads": threads, "rows": rows}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--threads", type=int, default=1, help="BLAS threads (threadpoolctl)")
    p.add_argument("--sizes", type=int, nargs="+", default=[1800, 20000, 100000])
    p.add_argument("--sklearn-max", type=int, default=5000, help="largest N scikit-learn is run at")
    p.add_argument("--repeat", type=int, default=3, help="fits per size and library (the median is shown)")
    a = p.parse_args(argv)
    if a.repeat < 1:
        p.error(f"--repeat must be at least 1, got {a.repeat}")
    run(a.sizes, a.threads, a.sklearn_max, a.repeat)


if __name__ == "__main__":
    main()
