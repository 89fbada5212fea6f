"""Loop latency of `ubot run` in the digital twin: capture -> command sent, per frame.

Runs `ubot run follow --twin` (a closed-loop circle, the C++ core steering) and prints
the latency distribution against the frame budget, and how fast the twin ran. With
`--online` it runs `ubot run experiment --twin --online 5` instead: the corrected runs'
model learns every frame (the O(M²) update and a new heading solver per frame). The
emulator's execution is not in the latency: the twin's clock stops while the host works.

    .venv/bin/python bench/loop/bench_latency.py [--size-um 120] [--gain 3] [--online]
"""
import argparse
import tempfile
import time
from pathlib import Path

from ubot.loop.config import resolve
from ubot.loop.run import run


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size-um", type=float, default=120.0, help="circle diameter (sets the duration)")
    ap.add_argument("--gain", type=float, default=3.0)
    ap.add_argument("--online", action="store_true", help="an experiment whose corrected runs learn online")
    args = ap.parse_args()
    if args.online:
        settings = {"mode": "experiment", "idle_steps": 30, "learn_steps": 240, "sweeps": 2, "run_steps": 90,
                    "trials": 1, "online_tau_s": 5.0}
    else:
        settings = {"mode": "follow", "path": "circle", "path_size_um": args.size_um,
                    "feedback_gain_per_s": args.gain}
    with tempfile.TemporaryDirectory() as tmp:
        cfg = resolve(overrides={**settings, "twin": True, "progress": False, "out_dir": str(Path(tmp) / "bench")})
        t0 = time.perf_counter()
        rep = run(cfg, say=lambda m: None)
        wall = time.perf_counter() - t0
    lat = rep["latency"]
    emulated = rep["follow"]["duration_s"] if not args.online else lat["frames"] / cfg.fps
    print(f"frames {lat['frames']}  emulated {emulated:.1f} s  wall {wall:.1f} s  "
          f"(twin at {emulated / wall:.2f}x real time)")
    print(f"latency capture->sent [ms]: p50 {lat['p50_ms']:.3f}  p90 {lat['p90_ms']:.3f}  p99 {lat['p99_ms']:.3f}  "
          f"p99.9 {lat['p999_ms']:.3f}  max {lat['max_ms']:.3f}  mean {lat['mean_ms']:.3f}")
    print(f"frame budget {lat['frame_budget_ms']:.1f} ms: p99 uses {100 * lat['p99_share_of_budget']:.1f} %, "
          f"{lat['over_budget_frames']} frames over budget")
    if not args.online:
        print(f"path error: rms {rep['follow_metrics']['rms_error_um']:.2f} um")


if __name__ == "__main__":
    main()
