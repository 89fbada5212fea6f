"""Exhaustive check of the C++ heading solve against a dense grid (the issue's criterion).

100 000 random desired velocities with |v_d| up to 1.5·â0·f; for each, the solve's cost
must not exceed the best of a 100 000-point heading grid by more than 1e-9 relative.
Prints the worst relative excess per path. Minutes of numpy; not part of `make test`
(tests/python/test_core_parity.py runs the same check on 3 000 velocities).

    .venv/bin/python bench/check_solver_global.py [--n 100000] [--grid 100000]
"""
import argparse
import time

import numpy as np


from ubot import _core, control, learn
from ubot.experiment.schedules import simulate_learning
from ubot.sim import RollingUbotEnv


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--grid", type=int, default=100_000)
    args = ap.parse_args(argv)
    log = simulate_learning(RollingUbotEnv(model_mismatch=True))
    model = learn.fit_from_log(log)
    cm = control.core_model(model)
    rng = np.random.default_rng(11)
    r = 1.5 * model.a0_hat_um * 10.0 * np.sqrt(rng.uniform(0, 1, args.n))
    th = rng.uniform(-np.pi, np.pi, args.n)
    vd = np.column_stack([r * np.cos(th), r * np.sin(th)])
    grid = np.linspace(-np.pi, np.pi, args.grid, endpoint=False)
    vg = cm.velocity(grid, np.full(grid.size, 10.0))
    t0 = time.perf_counter()
    j_grid = np.empty(args.n)
    for lo in range(0, args.n, 64):
        c = vd[lo:lo + 64]
        j_grid[lo:lo + 64] = ((vg[None] - c[:, None]) ** 2).sum(2).min(1)
    t_grid = time.perf_counter() - t0
    for name, path in (("exact", _core.HeadingSolver.Path.exact), ("fast", _core.HeadingSolver.Path.fast)):
        s = _core.HeadingSolver(cm, 10.0, 0.0, path)
        alpha = s.solve(vd)[0]
        j = ((cm.velocity(alpha, np.full(args.n, 10.0)) - vd) ** 2).sum(1)
        excess = (j - j_grid) / np.maximum(j_grid, 1e-300)
        bad = int((j > j_grid * (1 + 1e-9) + 1e-12).sum())
        print(f"{name}: {args.n} solves vs {args.grid}-point grid: worst relative excess {excess.max():.2e}, "
              f"{bad} above 1e-9, solve at or below grid in {(j <= j_grid).mean() * 100:.1f} % (grid {t_grid:.0f} s)")


if __name__ == "__main__":
    main()
