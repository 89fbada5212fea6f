"""Per-frame latency of the MPC (ubot._core.MpcPlanner), warm-started at frame rate.

A model trained on the simulator's learning sweep; the planner follows a figure-8 in
closed loop on the simulator (one core), timing each ``step`` (the optimisation alone,
and the whole ``Mpc.act`` with the observer).  Prints p50/p99/max per horizon; never
asserts on time.

    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_mpc.py [--horizons 15 30 60] [--frames 600]
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

from ubot.experiment.schedules import simulate_learning
from ubot.learn import fit_from_log
from ubot.policies import Mpc
from ubot.sim import RollingUbotEnv


class TimedPlanner:
    """The planner, with each ``step`` timed (everything else passed through)."""

    def __init__(self, planner, out: list, cpu: list):
        self._p, self._out, self._cpu = planner, out, cpu

    def step(self, *a):
        t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
        r = self._p.step(*a)
        self._out.append((time.perf_counter_ns() - t0) / 1e6)
        self._cpu.append((time.thread_time_ns() - c0) / 1e6)  # CPU time: without the waits of a shared machine
        return r

    def __getattr__(self, name):
        return getattr(self._p, name)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizons", type=int, nargs="+", default=[15, 30, 60])
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--obstacles", type=int, default=3, help="cells near the path")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    env = RollingUbotEnv(rig_seed=args.seed)
    model = fit_from_log(simulate_learning(env, seed=args.seed))
    print(f"model: {model.training.get('learner', '?')} learner, {model.training.get('n_rows', '?')} rows; load {os.getloadavg()[0]:.2f} (1-min average) "
          f"on {os.cpu_count()} cores")
    report_load = lambda: print(f"load now {os.getloadavg()[0]:.2f}")  # noqa: E731
    cells = np.array([[30.0 * np.cos(k), 20.0 + 25.0 * np.sin(k), 4.0] for k in range(args.obstacles)])
    print("step: MpcPlanner.step wall time; cpu: its thread's CPU time (the waits of a loaded machine left out); "
          "act: the whole Mpc.act, wall")
    print(f"{'H':>4} {'settings':<22} {'step p50 ms':>11} {'p99 ms':>7} {'max ms':>7} {'cpu p50 ms':>10} {'cpu p99 ms':>10} "
          f"{'act p99 ms':>10} {'frames':>6}")
    # "local": Gauss–Newton on the warm plan only; "+detours": a second plan on the route past
    # the other side of the nearest cell the reference crosses; "+global": a plan from the
    # model's global inverse as well; "+barrier" (the default): the first command's barrier
    # near a cell; "before": the settings before the global candidate (3 iterations, tight
    # rate limits); "no table": the default with the model evaluated exactly
    configs = (("local", dict(detours=False, global_candidate=False, barrier_rate=0.0)),
               ("+detours", dict(global_candidate=False, barrier_rate=0.0)),
               ("+detours +global", dict(barrier_rate=0.0)),
               ("+barrier (default)", {}),
               ("before", dict(global_candidate=False, barrier_rate=0.0, iterations=3, df_max_hz=0.5,
                               dalpha_max_rad=0.6, w_df=2e-3, w_dalpha=2e-2)),
               ("default, no table", dict(table=False)))
    for label, kw in configs:
        for h in args.horizons:
            pol = Mpc(model, horizon_s=h / 30.0, path_size_um=100.0, **kw)
            obs, _ = env.reset(seed=args.seed)
            pol.reset("figure8", cells)
            step_ms, cpu_ms, act_ms = [], [], []
            pol.planner = TimedPlanner(pol.planner, step_ms, cpu_ms)
            for k in range(args.frames):
                t0 = time.perf_counter_ns()
                a, g, f = pol.act(k / 30.0, obs[:2])
                act_ms.append((time.perf_counter_ns() - t0) / 1e6)
                if pol.done:
                    break
                obs, *_ = env.step([a, g, f])
            s, c = np.array(step_ms[1:]), np.array(cpu_ms[1:])  # the first frame starts cold
            print(f"{h:4d} {label:<22} {np.percentile(s, 50):11.3f} {np.percentile(s, 99):7.3f} {s.max():7.3f} "
                  f"{np.percentile(c, 50):10.3f} {np.percentile(c, 99):10.3f} "
                  f"{np.percentile(act_ms[1:], 99):10.3f} {len(s):6d}")
    report_load()


if __name__ == "__main__":
    main()
