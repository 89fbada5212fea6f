"""Benchmark of ubot.track at the camera's size (1936×1464 mono), one core.

Prints frames per second of full-frame detection and of region tracking (frames
rendered beforehand and held in memory, so decoding and rendering are not timed) and
the localisation error (px) against read noise and blur on rendered frames.

    PYTHONPATH=python .venv/bin/python bench/vision/bench_tracking.py [--frames 60] [--quick]
"""
from __future__ import annotations

import argparse
import os
import time

import cv2
import numpy as np

from ubot.vision import detect, render, tracker


def _one_core():
    cv2.setNumThreads(1)
    try:  # pin to one CPU so numpy / OpenCV cannot spread
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    except (AttributeError, OSError):
        pass


def _best_fps(fn, frames, repeats=3) -> float:
    """Best of ``repeats`` passes (the machine may be shared: the best is the least disturbed)."""
    best = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        for f in frames:
            fn(f)
        best = max(best, len(frames) / (time.perf_counter() - t0))
    return best


def speed(n_frames: int, n_bots: int, diameter_px: float) -> dict:
    cfg = render.RenderConfig(diameter_px=diameter_px)
    traj = render.random_walk_trajectory(n_frames + 1, n_bots, cfg, seed=1)
    frames = list(render.Microscope(cfg, seed=2).frames(traj))
    detect_fps = _best_fps(lambda f: detect.detect(f, diameter_px, "dark"), frames[1:])

    def run_tracker():
        tr = tracker.Tracker(detect.TrackerConfig(n_bots=n_bots, diameter_px=diameter_px))
        tr.update(frames[0])  # start-up detection, not timed
        return tr

    best = 0.0
    for _ in range(3):
        tr = run_tracker()
        t0 = time.perf_counter()
        for f in frames[1:]:
            tr.update(f)
        best = max(best, n_frames / (time.perf_counter() - t0))
    t0 = time.perf_counter()
    render.render_frame(traj[0], np.random.default_rng(0), cfg)
    render_ms = 1000 * (time.perf_counter() - t0)
    return {"detect_fps": detect_fps, "region_fps": best, "render_ms": render_ms}


def accuracy(read_noise: float, blur: float, n_frames: int, diameter_px: float) -> dict:
    cfg = render.RenderConfig(read_noise=read_noise, blur_sigma_px=blur, diameter_px=diameter_px)
    traj = render.random_walk_trajectory(n_frames, 2, cfg, seed=7)
    tr = tracker.Tracker(detect.TrackerConfig(n_bots=2, diameter_px=diameter_px))
    est = np.array([tr.update(f) for f in render.Microscope(cfg, seed=3).frames(traj)])
    truth = traj[:, np.argsort(traj[0, :, 0])]
    err = np.linalg.norm(est - truth, axis=2)
    ok = np.isfinite(err)
    e = err[ok]
    sigma_bg = np.sqrt(cfg.background / cfg.gain + read_noise**2)
    return {"sigma": sigma_bg, "median": float(np.median(e)) if e.size else np.nan,
            "p95": float(np.percentile(e, 95)) if e.size else np.nan, "found": float(ok.mean())}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60, help="frames per speed run")
    ap.add_argument("--quick", action="store_true", help="fewer accuracy cases")
    args = ap.parse_args(argv)
    _one_core()
    print(f"ubot.track benchmark: 1936x1464 mono, one core (cv2 threads {cv2.getNumThreads()}), "
          f"load average {os.getloadavg()[0]:.1f}, frames in memory")
    print("\nspeed (best of 3 passes)")
    print(f"{'bots':>4} {'diameter px':>11} {'full-frame detect fps':>22} {'region tracking fps':>20} {'render ms':>10}")
    for n_bots, d in ((1, 64.0), (2, 64.0), (4, 64.0), (1, 26.0)):
        s = speed(args.frames, n_bots, d)
        print(f"{n_bots:>4} {d:>11.0f} {s['detect_fps']:>22.1f} {s['region_fps']:>20.1f} {s['render_ms']:>10.1f}")
    print("\nlocalisation error, 2 bots, diameter 64 px (contrast ~105 DN on 170 DN), px")
    print(f"{'read noise DN':>13} {'total noise DN':>14} {'blur px':>7} {'median':>7} {'p95':>7} {'found %':>8}")
    noises = (2.0, 10.0) if args.quick else (1.0, 2.0, 5.0, 10.0, 20.0)
    blurs = (1.5,) if args.quick else (0.8, 1.5, 3.0)
    n_acc = 15 if args.quick else 30
    for rn in noises:
        for b in blurs:
            a = accuracy(rn, b, n_acc, 64.0)
            print(f"{rn:>13.1f} {a['sigma']:>14.1f} {b:>7.1f} {a['median']:>7.3f} {a['p95']:>7.3f} {100 * a['found']:>8.1f}")
    print("\nsmall bots: diameter 26 px (22 um at 4x)")
    for rn in (2.0, 10.0):
        a = accuracy(rn, 1.5, n_acc, 26.0)
        print(f"{rn:>13.1f} {a['sigma']:>14.1f} {1.5:>7.1f} {a['median']:>7.3f} {a['p95']:>7.3f} {100 * a['found']:>8.1f}")


if __name__ == "__main__":
    main()
