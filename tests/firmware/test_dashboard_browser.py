"""``ubot run --twin --dashboard`` watched and stopped from a real browser (Debian's
headless Chromium driven by Playwright): the page shows the frame and the path, the
state is readable, Stop ends the run with the coils off."""
import json
import shutil
import subprocess
import sys
import time
import urllib.request

import cv2
import numpy as np
import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _state(url):
    with urllib.request.urlopen(url.rstrip("/") + "/state.json", timeout=10) as r:
        return json.loads(r.read())


@pytest.mark.skipif(CHROMIUM is None, reason="no chromium (apt-get install chromium; `make deps` does)")
def test_watch_and_stop_a_twin_run_from_the_browser(fw_build, tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright not installed (the [test] extra)")
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "ubot.cli", "run", "experiment", "--twin", "--quiet",
                             "--idle-steps", "20", "--learn-steps", "3000", "--dashboard", "127.0.0.1:0",
                             "--out", str(out)], stderr=subprocess.PIPE, text=True)
    try:
        url = None
        for line in proc.stderr:  # the run prints the page's address before anything starts
            if line.startswith("dashboard: "):
                url = line.split()[1]
                break
        assert url, "no dashboard address printed"
        deadline = time.monotonic() + 300
        while _state(url)["frames"] < 60:  # idle, then rolling: a path to draw
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.5)
        with sync_api.sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox", "--disable-gpu"])
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.goto(url)
            page.wait_for_function("document.getElementById('frame').naturalWidth > 0", timeout=60000)
            page.wait_for_function("document.getElementById('phase').textContent == 'learn'", timeout=60000)
            shot = cv2.imdecode(np.frombuffer(page.locator("#frame").screenshot(), np.uint8), cv2.IMREAD_COLOR)
            state = page.evaluate("fetch('/state.json').then(r => r.json())")
            assert state["status"] == "running" and state["phase"] == "learn" and state["frames"] >= 60
            t_click = time.monotonic()
            page.click("#stop")
            proc.wait(timeout=60)
            t_exit = time.monotonic() - t_click
            browser.close()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    # the frame is drawn (a microscope image, not a blank), and so is the path (red)
    assert shot.shape[0] > 200 and shot.shape[1] > 300 and float(shot.std()) > 5
    red = (shot[:, :, 2] > 150) & (shot[:, :, 1] < 90) & (shot[:, :, 0] < 90)
    assert red.sum() > 30, "no path drawn"
    assert proc.returncode == 130
    rep = json.loads((out / "report.json").read_text())
    assert rep["stopped"]["by"] == "user" and rep["stopped"]["via"] == "dashboard"
    # within a second on the twin's clock (the rig's time; wall time here stretches with the machine's load)
    assert 0 <= rep["stopped"]["request_to_coils_off_frame_clock_s"] < 1.0, rep["stopped"]
    assert rep["coils_off"]["by"] == "host" and rep["coils_off"]["coils_on_at_end"] is False
    print(f"stop: request to coils off {rep['stopped']['request_to_coils_off_frame_clock_s'] * 1e3:.0f} ms of the "
          f"twin's clock, {rep['stopped']['request_to_coils_off_s'] * 1e3:.0f} ms of wall time, "
          f"to teardown done {rep['stopped']['request_to_teardown_done_s'] * 1e3:.0f} ms, "
          f"click to exit {t_exit:.2f} s")
