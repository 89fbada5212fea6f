"""The shared workbooks (issue #11): per robot, the command-to-motion lag the structured
learner estimates from all rows, and the held-out error (every third 2 s block held out,
0.5 s windows, rms over the three folds) with the lag estimated vs with no lag, beside the
paper's eq. 2 model; then the time of ``ubot report-fit``'s computation on each workbook.
Prints numbers from one run; asserts nothing.

    python bench/bench_workbooks.py [/work/shared/data/real/*.xlsx] [--no-report-fit]
"""
from __future__ import annotations

import argparse
import glob
import time
import warnings


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("books", nargs="*", default=sorted(glob.glob("/work/shared/data/real/*.xlsx")))
    p.add_argument("--no-report-fit", action="store_true")
    p.add_argument("--lag-only", action="store_true", help="only the lag per robot (no held-out fits)")
    a = p.parse_args(argv)
    from threadpoolctl import threadpool_limits

    from ubot.learn import fit_from_log
    from ubot.learn.heldout import lag_heldout, report_fit
    from ubot.vision.recordings import load_logs

    warnings.simplefilter("ignore")
    with threadpool_limits(1):
        for book in a.books:
            logs = load_logs(book)
            print(f"== {book}")
            print(f"{'robot':40s} {'rows':>6} {'lag fr':>7} {'lag ms':>7} {'held-out lag':>13} {'no lag':>7} "
                  f"{'eq. 2':>7} {'(um/s)':>7}")
            for name, log in logs:
                t0 = time.perf_counter()
                m = fit_from_log(log, warn=False)
                if a.lag_only:
                    print(f"{name[:40]:40s} {len(log):6d} {m.lag_frames:7.2f} {1e3 * m.lag_s:7.0f}   "
                          f"({time.perf_counter() - t0:.0f} s; f input: {m.f_is_input})", flush=True)
                    continue
                h = lag_heldout(log)
                r = h["rms_um_s"]
                print(f"{name[:40]:40s} {len(log):6d} {m.lag_frames:7.2f} {1e3 * m.lag_s:7.0f} {r['auto']:13.3f} "
                      f"{r['0.0']:7.3f} {r['parametric']:7.3f}   ({time.perf_counter() - t0:.0f} s; fold lags "
                      f"{', '.join(f'{v:.2f}' for v in h['lag_frames']['auto'])})", flush=True)
            if not (a.no_report_fit or a.lag_only):
                t0, c0 = time.perf_counter(), time.process_time()
                report_fit(logs)
                print(f"report-fit computation: {time.perf_counter() - t0:.1f} s wall, "
                      f"{time.process_time() - c0:.1f} s cpu", flush=True)


if __name__ == "__main__":
    main()
