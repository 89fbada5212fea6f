"""Cost per row of ``ubot solve --batch`` and ``ubot predict --batch``, CSV in and out included.

One run: a model trained on the simulator's sweep, a batch CSV of N desired velocities
(default 200 000), then the whole command in a subprocess (interpreter start, imports,
model load, read, solve, write), timed end to end, and its parts timed in process
(``ubot.io.table`` read and write against the standard library's ``csv`` module doing the
same, row by row, as ubot did before).

    .venv/bin/python bench/bench_batch.py [--rows 200000]
"""
from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ubot import learn
from ubot.control.headings import solve_batch
from ubot.experiment.schedules import simulate_learning
from ubot.io.table import read_table, write_table
from ubot.sim import RollingUbotEnv


def _csv_module_read(path) -> dict:
    with open(path, newline="") as fh:
        rows = csv.reader(fh)
        header = next(rows)
        cols = {h: [] for h in header}
        for row in rows:
            for h, cell in zip(header, row):
                cols[h].append(float(cell))
    return {h: np.asarray(v) for h, v in cols.items()}


def _csv_module_write(path, cols: dict) -> None:
    names = list(cols)
    with open(path, "w", newline="") as fh:
        fh.write(",".join(names) + "\n")
        for i in range(len(cols[names[0]])):
            fh.write(",".join(repr(float(cols[k][i])) for k in names) + "\n")


def _timed(fn, *a):
    t0 = time.perf_counter()
    out = fn(*a)
    return out, time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=200_000)
    args = ap.parse_args(argv)
    n = args.rows
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        model = learn.fit_from_log(simulate_learning(RollingUbotEnv(model_mismatch=True)))
        model.save(d / "m.json")
        rng = np.random.default_rng(0)
        r = 1.2 * model.a0_hat_um * model.f_fixed_hz * np.sqrt(rng.uniform(0, 1, n))
        th = rng.uniform(-np.pi, np.pi, n)
        write_table(d / "in.csv", {"vx_des": r * np.cos(th), "vy_des": r * np.sin(th)})
        ubot = [sys.executable, "-m", "ubot.cli"]
        t0 = time.perf_counter()
        subprocess.run(ubot + ["solve", str(d / "m.json"), "--batch", str(d / "in.csv"), "-o", str(d / "out.csv")],
                       check=True, capture_output=True)
        t_solve_cmd = time.perf_counter() - t0
        write_table(d / "pin.csv", {"alpha": th, "f": np.full(n, model.f_fixed_hz)})
        t0 = time.perf_counter()
        subprocess.run(ubot + ["predict", str(d / "m.json"), "--batch", str(d / "pin.csv"), "-o", str(d / "pout.csv")],
                       check=True, capture_output=True)
        t_predict_cmd = time.perf_counter() - t0
        t0 = time.perf_counter()
        subprocess.run(ubot + ["--version"], check=True, capture_output=True)
        t_start = time.perf_counter() - t0

        tab, t_read = _timed(read_table, d / "in.csv")
        _, t_read_csv = _timed(_csv_module_read, d / "in.csv")
        vd = np.column_stack([tab["vx_des"], tab["vy_des"]])
        alpha, t_solve = _timed(solve_batch, model, vd, np.full(n, model.f_fixed_hz), "corrected", 0.0, "auto", "auto")
        tab["alpha"] = alpha
        _, t_write = _timed(write_table, d / "o1.csv", tab)
        _, t_write_csv = _timed(_csv_module_write, d / "o2.csv", tab)
        same = np.array_equal(read_table(d / "o1.csv")["alpha"], read_table(d / "o2.csv")["alpha"])
    us = 1e6 / n
    print(f"ubot solve/predict --batch, {n} rows (one run, times per row)")
    print(f"  ubot solve --batch, whole command:    {t_solve_cmd * us:7.2f} µs/row  ({t_solve_cmd:.2f} s)")
    print(f"  ubot predict --batch, whole command:  {t_predict_cmd * us:7.2f} µs/row  ({t_predict_cmd:.2f} s)")
    print(f"  of which interpreter + imports (ubot --version): {t_start:.2f} s")
    print(f"  read:  ubot.io.table {t_read * us:6.2f} µs/row, csv module row by row {t_read_csv * us:6.2f} µs/row "
          f"({t_read_csv / t_read:.1f}x)")
    print(f"  solve: C++ core (--path auto) {t_solve * us:6.2f} µs/row")
    print(f"  write: ubot.io.table {t_write * us:6.2f} µs/row, repr row by row {t_write_csv * us:6.2f} µs/row "
          f"({t_write_csv / t_write:.1f}x); same numbers read back: {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
