"""Accuracy grid of issue #11: simulated learning sweeps (1800 rows at 10 Hz, the default
tracking noise 0.1 µm and Brownian motion) on ``RigParams.sample`` rigs at scale 1 and 2,
``--rigs`` rigs × ``--seeds`` seeds each; the structured learner against the paper's.
Prints per sweep and a summary: rms |v̂ − v_true| over α (µm/s), its ratio paper/structured,
the learned tracking σ_p and process q against the simulator's, length scales on a bound;
with ``--lags`` the lag estimate on rigs with known lags instead.  Asserts nothing.

    python bench/bench_accuracy.py [--rigs 20] [--seeds 0 1 2] [--scales 1 2] [--lags 0 1 2 3 4]
"""
from __future__ import annotations

import argparse
import time


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rigs", type=int, default=20)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--scales", type=float, nargs="+", default=[1.0, 2.0])
    p.add_argument("--no-brownian", action="store_true", help="diagnostic: tracking noise only")
    p.add_argument("--lags", type=float, nargs="*", default=None, help="known lags (frames): lag grid instead")
    a = p.parse_args(argv)
    from threadpoolctl import threadpool_limits

    from ubot.experiment import accuracy

    t0 = time.perf_counter()
    with threadpool_limits(1):
        if a.lags:
            print(f"{'lag true':>9} {'scale':>5} {'rig':>3} {'seed':>4} {'lag est':>8} {'|err|':>6}")
            errs = []
            for lag in a.lags:
                for r in accuracy.grid(a.rigs, a.seeds, a.scales, lag_frames=lag, learners=("structured",)):
                    errs.append(abs(r.lag_frames - r.true_lag_frames))
                    print(f"{r.true_lag_frames:9.2f} {r.scale:5.1f} {r.rig:3d} {r.seed:4d} {r.lag_frames:8.2f} {errs[-1]:6.2f}",
                          flush=True)
            print(f"lag: {len(errs)} sweeps, max |error| {max(errs):.2f} frames, "
                  f"{sum(e <= 0.5 for e in errs)}/{len(errs)} within half a frame ({time.perf_counter() - t0:.0f} s)")
            return
        print(f"{'scale':>5} {'rig':>3} {'seed':>4} {'rms new':>8} {'rms paper':>9} {'ratio':>6} "
              f"{'sigma_p':>8} {'q':>8} {'q true':>8} bound")

        def show(r):
            print(f"{r.scale:5.1f} {r.rig:3d} {r.seed:4d} {r.rms['structured']:8.3f} {r.rms['paper']:9.3f} "
                  f"{r.rms['paper'] / r.rms['structured']:6.2f} {r.tracking_um:8.4f} {r.process_um2_s:8.4f} "
                  f"{r.true_process_um2_s:8.4f} {len(r.on_bound)}", flush=True)

        res = accuracy.grid(a.rigs, a.seeds, a.scales, on_result=show, brownian=not a.no_brownian)
    for scale in a.scales:
        s = accuracy.summary([r for r in res if r.scale == scale])
        print(f"scale {scale:g}: {s['n']} sweeps; rms median new {s['rms_structured_median']:.3f} vs paper "
              f"{s['rms_paper_median']:.3f} µm/s; ratio paper/new median {s['ratio_median']:.2f}, worst {s['ratio_min']:.2f}, "
              f"of mean rms {s['ratio_mean_of_rms']:.2f}; noise rel. error max: tracking {s['tracking_rel_err_max']:.1%}, "
              f"process {s['process_rel_err_max']:.1%}; learned/true mean ± sd: tracking {s['tracking_ratio_mean_sd'][0]:.3f} ± "
              f"{s['tracking_ratio_mean_sd'][1]:.3f}, process {s['process_ratio_mean_sd'][0]:.3f} ± {s['process_ratio_mean_sd'][1]:.3f} "
              f"({s['process_within_20pct']}/{s['n']} within 20 %); fits with a length scale on a bound: {s['on_bound']}")
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
