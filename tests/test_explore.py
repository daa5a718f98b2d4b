"""The explorer in a real headless Chromium (Debian's chromium + chromium-driver; issue 6)."""

import os
import shutil
import socket
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SHOTS = Path(__file__).resolve().parent / "_artifacts" / "screenshots"
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
DRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"


@pytest.fixture(scope="module")
def server():
    from torcreep.viz.explore import serve

    srv = serve(block=False)
    yield srv
    srv.stop()


@pytest.fixture(scope="module")
def browser():
    if not (os.path.exists(CHROMIUM) and os.path.exists(DRIVER)):
        pytest.skip(f"Chromium or chromedriver missing ({CHROMIUM}, {DRIVER}): "
                    "apt-get install chromium chromium-driver (.ci/run does)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    profile = tempfile.mkdtemp(prefix="torcreep-chromium-")
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--window-size=1400,1800", f"--user-data-dir={profile}"):
        opts.add_argument(flag)
    drv = webdriver.Chrome(service=Service(DRIVER), options=opts)
    drv.set_page_load_timeout(60)
    yield drv
    drv.quit()
    shutil.rmtree(profile, ignore_errors=True)


def _wait(fn, timeout=30.0, what="condition"):
    end = time.time() + timeout
    last = None
    while time.time() < end:
        try:
            last = fn()
            if last:
                return last
        except Exception as exc:  # element not there yet
            last = exc
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}: {last!r}")


def _traces(drv, graph_id):
    return drv.execute_script(
        f"const g = document.querySelector('#{graph_id} .js-plotly-plot');"
        "return g && g.data ? g.data.map(t => Array.from(t.y || []).slice(0, 60)) : null;")


def _open(drv, server, tab_label):
    from selenium.webdriver.common.by import By

    drv.get(f"http://127.0.0.1:{server.port}/")
    _wait(lambda: drv.find_elements(By.ID, "tabs"), what="the page")
    tab = _wait(lambda: [e for e in drv.find_elements(By.CSS_SELECTOR, ".tab")
                         if e.text.strip() == tab_label], what=f"tab {tab_label}")[0]
    tab.click()


def _set(drv, element_id, text):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    el = drv.find_element(By.ID, element_id)
    el.send_keys(Keys.CONTROL, "a")
    el.send_keys(Keys.DELETE)
    el.send_keys(str(text), Keys.ENTER)


def _not_blank(path):
    from PIL import Image

    img = np.asarray(Image.open(path).convert("RGB"), dtype=float)
    assert img.std() > 10.0, f"{path} looks blank"
    assert len(np.unique(img.reshape(-1, 3)[::97], axis=0)) > 20, f"{path} has hardly any colours"


@pytest.mark.parametrize("tab,graph", [("Track", "t-passes-graph"), ("Compare", "c-graph"),
                                       ("Twin-disc", "d-graph"), ("Creep curves", "k-graph"),
                                       ("Measured data", None)])
def test_each_page_loads_and_its_screenshot_is_not_blank(server, browser, tab, graph):
    from selenium.webdriver.common.by import By

    _open(browser, server, tab)
    if graph:
        traces = _wait(lambda: _traces(browser, graph), what=f"{graph} data")
        assert any(len(t) > 5 for t in traces)
    else:
        _wait(lambda: browser.find_elements(By.ID, "m-run"), what="the diagnosis button")
    time.sleep(0.5)
    SHOTS.mkdir(parents=True, exist_ok=True)
    shot = SHOTS / f"{tab.lower().replace(' ', '_')}.png"
    browser.save_screenshot(str(shot))
    _not_blank(shot)


def test_changing_the_product_changes_the_plotted_data(server, browser):
    from selenium.webdriver.common.by import By

    _open(browser, server, "Track")
    before = _wait(lambda: _traces(browser, "t-passes-graph"), what="initial data")
    browser.find_element(By.ID, "t-product").click()  # Dash 4: a button opening a list
    _wait(lambda: [o for o in browser.find_elements(By.CSS_SELECTOR, "[role=option]")
                   if o.text.strip() == "TOR-oil"], what="the product list")[0].click()
    after = _wait(lambda: (lambda t: t if t and t != before else None)(_traces(browser, "t-passes-graph")),
                  what="new data")
    assert np.mean(after[-1]) < np.mean(before[-1]) - 0.05  # the oil lowers friction (C9)


def test_negative_dose_shows_a_message_and_the_server_keeps_serving(server, browser):
    from selenium.webdriver.common.by import By

    _open(browser, server, "Track")
    _wait(lambda: _traces(browser, "t-passes-graph"), what="initial data")
    _set(browser, "t-dose", "-0.2g")
    msg = _wait(lambda: browser.find_element(By.ID, "t-error").text, what="the error message")
    assert msg == "Cannot simulate: dose = -0.0002 is outside the accepted range > 0 kg"
    assert "Traceback" not in browser.page_source
    before = _traces(browser, "t-passes-graph")
    _set(browser, "t-dose", "0.05g")
    _wait(lambda: browser.find_element(By.ID, "t-error").text == "", what="the message to clear")
    _wait(lambda: _traces(browser, "t-passes-graph") != before, what="a new plot")


def test_uploading_the_example_measurements_names_the_cause(server, browser):
    from selenium.webdriver.common.by import By

    _open(browser, server, "Measured data")
    csv_in = _wait(lambda: browser.find_elements(By.CSS_SELECTOR, "#m-csv input[type=file]"),
                   what="the CSV upload input")[0]
    toml_in = browser.find_element(By.CSS_SELECTOR, "#m-toml input[type=file]")
    csv_in.send_keys(str(ROOT / "docs" / "examples" / "twin_disc_fm_a.csv"))
    toml_in.send_keys(str(ROOT / "docs" / "examples" / "twin_disc_fm_a.toml"))
    _wait(lambda: "twin_disc_fm_a.csv" in browser.find_element(By.ID, "m-csv-name").text,
          what="the CSV upload")
    browser.find_element(By.ID, "m-run").click()
    cause = _wait(lambda: browser.find_element(By.ID, "m-cause").text, timeout=120,
                  what="the named cause")
    assert cause == "Cause: measurement_gain"
    assert "clean_friction_drift" in browser.find_element(By.ID, "m-report").text
    SHOTS.mkdir(parents=True, exist_ok=True)
    browser.save_screenshot(str(SHOTS / "measured_data_diagnosis.png"))
    _not_blank(SHOTS / "measured_data_diagnosis.png")


def test_server_binds_loopback_only(server):
    assert server.httpd.server_address[0] == "127.0.0.1"
    with socket.create_connection(("127.0.0.1", server.port), timeout=5):
        pass
    # this machine's other addresses must not reach it
    out = subprocess.run(["hostname", "-I"], capture_output=True, text=True).stdout.split()
    others = [a for a in out if not a.startswith("127.") and ":" not in a]
    if not others:
        pytest.skip("this machine has no non-loopback IPv4 address to try")
    with pytest.raises(OSError):
        socket.create_connection((others[0], server.port), timeout=3).close()


def test_scenario_upload_sets_the_track_inputs(server, browser, tmp_path):
    from selenium.webdriver.common.by import By

    f = tmp_path / "study.toml"
    f.write_text('[product]\nname = "FM-B"\n[application]\ndose = "0.1g"\nevery = 3\n'
                 '[traffic]\npasses = 37\n[track]\nlength = 120.0\n')
    _open(browser, server, "Track")
    _wait(lambda: _traces(browser, "t-passes-graph"), what="initial data")
    browser.find_element(By.CSS_SELECTOR, "#t-load-toml input[type=file]").send_keys(str(f))
    _wait(lambda: browser.find_element(By.ID, "t-passes").get_attribute("value") == "37",
          what="the uploaded passes")
    assert browser.find_element(By.ID, "t-every").get_attribute("value") == "3"
    assert "FM-B" in browser.find_element(By.ID, "t-product").text


def test_saved_scenario_is_the_command_line_toml_and_plots_export_csv(tmp_path):
    # The page's Save button writes study_to_dict of the page's study: the same
    # file `torcreep field --scenario` reads; CSV export writes every trace.
    import tomli_w

    from torcreep.cli import main
    from torcreep.studies.scenario import study_to_dict
    from torcreep.viz.explore import TRACK_DEFAULTS, _study, figure_csv, track_figures

    values = dict(TRACK_DEFAULTS, passes=12, length=60, every=2)
    f1, f2, study = track_figures(values, 12, "1,12")
    path = tmp_path / "saved.toml"
    path.write_text(tomli_w.dumps(study_to_dict(_study(values))))
    assert main(["field", "--scenario", str(path), "--keep", "12", "--out", str(tmp_path / "o")]) == 0
    rows = np.loadtxt(tmp_path / "o" / "profiles.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(rows[:, 2], f2.to_dict()["data"][-1]["y"], rtol=1e-9)
    csv_text = figure_csv(f2.to_dict())
    lines = csv_text.splitlines()
    assert lines[0] == "trace,x,y" and len(lines) == 1 + 2 * len(study.scenario.x)
    assert lines[1].startswith("pass 1,0.0,")
