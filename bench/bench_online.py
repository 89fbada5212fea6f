"""Offline vs online (issue #11) in the simulator: Table I of the offline structured model
and of one that keeps learning during the trials (``experiment.online``), beside the true
plant's best command (the ceiling, which knows the drift at every moment), on the default
mismatched rig (a) whose drift steps and then ramps after the first trial and (b) whose
drift is constant.  Prints the tables and the ratios online/offline; asserts nothing.

    python bench/bench_online.py [--trials 10] [--tau 5] [--step 2 -1.5] [--ramp 0.1 0.05] [--forget drift|all]
"""
from __future__ import annotations

import argparse
import dataclasses
import time


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=10)
    p.add_argument("--tau", type=float, default=5.0, help="forgetting time constant (s); 0: none")
    p.add_argument("--step", type=float, nargs=2, default=[2.0, -1.5], help="drift step (µm/s)")
    p.add_argument("--ramp", type=float, nargs=2, default=[0.1, 0.05], help="drift ramp (µm/s²)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--forget", choices=("drift", "all"), default="drift",
                   help="which weights forget: the heading-independent ones, or all")
    a = p.parse_args(argv)
    from threadpoolctl import threadpool_limits

    from ubot.experiment import online
    from ubot.experiment.metrics import TABLE_ROWS
    from ubot.experiment.schedules import ExperimentSettings
    from ubot.sim import RigParams

    cfg = ExperimentSettings(seed=a.seed)
    learn_s = (cfg.idle_steps + cfg.learn_steps) / 30.0
    change_at = learn_s + online.GAP_S + cfg.run_steps / 30.0 + online.GAP_S  # after the first trial
    base = RigParams.mismatched()
    rigs = {"drift steps then ramps": dataclasses.replace(base, drift_change_at_s=change_at,
                                                          drift_step_um_s=tuple(a.step), drift_ramp_um_s2=tuple(a.ramp)),
            "constant drift": base}
    t0 = time.perf_counter()
    with threadpool_limits(1):
        for name, rig in rigs.items():
            out = online.run(rig, cfg, trials=a.trials, tau_s=a.tau or None, seed=a.seed, forget=a.forget)
            print(f"== {name} ({a.trials} trials, tau {a.tau:g} s, forget {a.forget})")
            print(f"{'':22s} {'baseline':>9s} {'offline':>9s} {'online':>9s} {'online/offline':>15s} "
                  f"{'ceiling':>9s} {'online/ceiling':>15s}")
            for label, key, unit in TABLE_ROWS:
                b = out["tables"]["offline"][key]["baseline"]
                off = out["tables"]["offline"][key]["corrected"]
                on = out["tables"]["online"][key]["corrected"]
                best = out["tables"]["offline"][key]["oracle"]
                print(f"{label:22s} {b:9.2f} {off:9.2f} {on:9.2f} {on / off:14.2f}x {best:9.2f} {on / best:14.2f}x  "
                      f"{unit}", flush=True)
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
