"""Explorer: time to re-render the Track page after one input change, 100 passes x 100 points.

    python bench/bench_explore.py

Measures the callback alone (Python) and, where Debian's chromium and
chromedriver are installed, the round trip in headless Chromium: change the
number of passes, wait until the plot shows new data. Goal: within one second.
"""

from __future__ import annotations

import math
import shutil
import statistics
import tempfile
import time

from torcreep.viz.explore import TRACK_DEFAULTS, serve, track_figures

DX = 2 * math.pi * 0.46
VALUES = dict(TRACK_DEFAULTS, passes=100, length=99 * DX + 0.5 * DX)


def callback_times(n=10):
    out = []
    for i in range(n):
        t = time.perf_counter()
        track_figures(dict(VALUES, passes=100 - i % 2), 100, "1,10,50,100")
        out.append(time.perf_counter() - t)
    return out


def browser_times(n=6):
    if not (shutil.which("chromium") and shutil.which("chromedriver")):
        return None
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    srv = serve(block=False)
    opts = webdriver.ChromeOptions()
    opts.binary_location = shutil.which("chromium")
    for f in ("--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run",
              "--disable-background-networking", "--disable-component-update", "--disable-sync",
              f"--user-data-dir={tempfile.mkdtemp()}"):
        opts.add_argument(f)
    drv = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)
    probe = ("const g=document.querySelector('#t-passes-graph .js-plotly-plot');"
             "return g && g.data ? [g.data[0].x.length, g.data[0].y[5]] : null;")

    def wait(cond, timeout=30.0):
        end = time.perf_counter() + timeout
        while time.perf_counter() < end:
            v = drv.execute_script(probe)
            if cond(v):
                return v
            time.sleep(0.005)
        raise TimeoutError("the plot did not update")

    def type_into(element_id, text):
        box = drv.find_element(By.ID, element_id)
        box.send_keys(Keys.CONTROL, "a")
        box.send_keys(Keys.DELETE)
        box.send_keys(text, Keys.TAB)  # Dash 4 number inputs commit on blur

    try:
        drv.get(f"http://127.0.0.1:{srv.port}/")
        wait(lambda v: v is not None)
        type_into("t-length", f"{VALUES['length']:.4f}")
        wait(lambda v: v is not None and v[0] == 100)  # 100 track points
        out = []
        for i in range(n):
            before = drv.execute_script(probe)
            t = time.perf_counter()
            type_into("t-creepage", f"{0.02 + 0.005 * i:.3f}")  # on the input's step
            wait(lambda v: v != before)
            out.append(time.perf_counter() - t)
        return out
    finally:
        drv.quit()
        srv.stop()


def main() -> None:
    cb = callback_times()
    br = browser_times()
    print("Track page, 100 passes x 100 points, one input changed (goal: re-render within 1 s)")
    print(f"{'path':<40}{'median [s]':>12}{'max [s]':>10}")
    print(f"{'callback (simulate + figures)':<40}{statistics.median(cb):>12.3f}{max(cb):>10.3f}")
    if br is None:
        print(f"{'browser round trip':<40}{'(no chromium)':>12}")
    else:
        print(f"{'browser round trip (headless Chromium)':<40}{statistics.median(br):>12.3f}{max(br):>10.3f}")


if __name__ == "__main__":
    main()
