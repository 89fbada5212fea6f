"""The loop's latency with the dashboard on (a client pulling frames at ~10 Hz and the
state at 4 Hz) and off, in one run, on the twin (needs `make firmware-build`).

    PYTHONPATH=python .venv/bin/python bench/bench_dashboard.py [--learn-steps 400]

Prints p50/p99/max of capture → sent per setting and their ratios. The client runs in a
thread of the same process, so it also competes for the interpreter: a browser on
another process costs the loop less than this.
"""
from __future__ import annotations

import argparse
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

from ubot.loop.config import resolve
from ubot.loop.run import run


def _client(url_box, stop):
    while not stop.is_set():
        url = url_box.get("url")
        if url:
            for path in ("frame.jpg", "state.json", "state.json"):
                try:
                    urllib.request.urlopen(url + path, timeout=2).read()
                except Exception:  # noqa: BLE001 - the run may be between phases or ending
                    pass
                time.sleep(0.03)
        else:
            time.sleep(0.05)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--learn-steps", type=int, default=400)
    ap.add_argument("--run-steps", type=int, default=90)
    a = ap.parse_args()
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("off", "on"):
            over = {"twin": True, "progress": False, "idle_steps": 30, "learn_steps": a.learn_steps,
                    "sweeps": 1, "run_steps": a.run_steps, "out_dir": str(Path(tmp) / name)}
            box, stop = {}, threading.Event()
            if name == "on":
                over["dashboard"] = "127.0.0.1:0"
            th = threading.Thread(target=_client, args=(box, stop), daemon=True)
            th.start()

            def say(msg, box=box):
                if msg.startswith("dashboard: "):
                    box["url"] = msg.split()[1]

            rep = run(resolve(None, over), say=say)
            stop.set()
            rows[name] = rep["latency"]
    print(f"{'dashboard':10s} {'frames':>7s} {'p50 ms':>8s} {'p99 ms':>8s} {'max ms':>8s}")
    for name, lat in rows.items():
        print(f"{name:10s} {lat['frames']:7d} {lat['p50_ms']:8.2f} {lat['p99_ms']:8.2f} {lat['max_ms']:8.2f}")
    on, off = rows["on"], rows["off"]
    print(f"ratio on/off: p50 {on['p50_ms'] / off['p50_ms']:.2f}, p99 {on['p99_ms'] / off['p99_ms']:.2f}")


if __name__ == "__main__":
    main()
