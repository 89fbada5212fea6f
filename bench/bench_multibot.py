"""Per-frame time of the multi-bot planner (ubot._core.MultiBotPlanner.step): the LP over
the grid of commands, solved from scratch every frame, at several grid sizes.

Two models learned on the simulator's two-bot sweep; the planner steers both bots to
random goals in closed loop, each ``step`` timed.  Prints p50/p99/max (µs) and the
simplex pivots per frame; never asserts on time.

    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_multibot.py [--headings 60 120 240] [--cases 5]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from ubot.experiment.multibot import draw_case, learn_models
from ubot.policies.multibot import MultiBot
from ubot.sim.multi import MultiRollingUbotEnv


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--headings", type=int, nargs="+", default=[60, 120, 240])
    ap.add_argument("--cases", type=int, default=5)
    args = ap.parse_args()
    env = MultiRollingUbotEnv(initial_positions_um=[(0, 0), (100, 0)])
    models, _ = learn_models(env, seed=0)
    print(f"{'headings':>8} {'commands':>8} {'p50 us':>8} {'p99 us':>8} {'max us':>8} {'pivots p50':>10} {'frames':>7}")
    for h in args.headings:
        pol = MultiBot(models, f_candidates_hz=(4.0, 12.0), headings=h)
        rng = np.random.default_rng(1)
        times, pivots = [], []
        for c in range(args.cases):
            starts, goals = draw_case(rng, env.radii_um)
            obs, info = env.reset(seed=c, options={"positions_um": starts})
            pol.reset(goals)
            for _ in range(30 * 120):
                p = obs.reshape(2, 2)
                t0 = time.perf_counter()
                a, g, f = pol.act(info["t_s"], p)
                times.append(time.perf_counter() - t0)
                if pol.done:
                    break
                pivots.append(pol.last["pivots"])
                obs, _r, _te, _tr, info = env.step([a, g, f])
        q = 1e6 * np.percentile(times, [50, 99, 100])
        print(f"{h:>8} {len(pol.planner.alpha_grid):>8} {q[0]:>8.0f} {q[1]:>8.0f} {q[2]:>8.0f} "
              f"{np.median(pivots):>10.0f} {len(times):>7}")


if __name__ == "__main__":
    main()
