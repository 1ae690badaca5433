"""The operator console against outside references.

- Its JSON endpoints, over a log recorded by `gridsentry demo`, against the same log read by the
  `mcap` Python reader with `mcap_ros2`'s decoder (not gridsentry's code): frame k is the k-th
  telemetry message, rho is a_or / thermal limit from the recorded grid_info, the
  recommendation and the events are the ones recorded before the next telemetry.
- The page in a real browser (Debian's Chromium driven by Playwright for Python): the diagram
  draws every line of the grid, the slider moved to an attack's step shows the line as attacked
  and the attack in the event log, and the live console of `gridsentry demo --console` follows
  the loop. Screenshots go to target/test-artifacts/console/.
"""
import json
import os
import re
import shutil
import signal
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

REPO = Path(__file__).resolve().parents[2]
BIN = REPO / "target" / "release" / "gridsentry"
ARTIFACTS = REPO / "target" / "test-artifacts" / "console"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

pytestmark = pytest.mark.skipif(not BIN.exists(), reason="build target/release/gridsentry first")


def start_console(args):
    """Starts a gridsentry command that serves a console; returns (process, base URL)."""
    p = subprocess.Popen([str(BIN), *args], cwd=REPO, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    seen = []
    while time.time() < deadline:
        line = p.stderr.readline()
        if not line:
            break
        seen.append(line)
        m = re.search(r"(http://127\.0\.0\.1:\d+/)", line)
        if m:
            return p, m.group(1)
    p.kill()
    raise AssertionError("no console address printed: " + "".join(seen))


def stop(p):
    p.send_signal(signal.SIGTERM)
    try:
        out, err = p.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        p.kill()
        raise AssertionError("did not stop on SIGTERM")
    assert p.returncode == 0, err
    return out, err


def get(url):
    with urllib.request.urlopen(url, timeout=20) as r:
        return json.loads(r.read())


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    d = tmp_path_factory.mktemp("console-log")
    out = subprocess.run([str(BIN), "demo", "--record", str(d), "--steps", "60",
                          "--adversary", "random", "--json"], cwd=REPO, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    (log,) = list(d.glob("*.mcap"))
    return log


def read_log(path):
    """The log's messages in file order, decoded by mcap_ros2: [(topic, message)]."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(ch.topic, msg) for _, ch, _, msg in reader.iter_decoded_messages(log_time_order=False)]


@pytest.fixture(scope="module")
def replay(recorded):
    p, url = start_console(["console", "--log", str(recorded), "--addr", "127.0.0.1:0"])
    yield url
    stop(p)


def frames_of(messages):
    """Per frame: (telemetry, messages up to the next telemetry)."""
    cuts = [k for k, (t, _) in enumerate(messages) if t == "/gridsentry/telemetry"]
    return [(messages[c][1], messages[: (cuts[i + 1] if i + 1 < len(cuts) else len(messages))])
            for i, c in enumerate(cuts)]


def test_endpoints_match_the_log_read_by_mcap(recorded, replay):
    messages = read_log(recorded)
    info = next(m for t, m in messages if t == "/gridsentry/grid_info")
    frames = frames_of(messages)
    api_info = get(replay + "api/info")
    assert [l["name"] for l in api_info["lines"]] == list(info.line_names)
    assert [s["name"] for s in api_info["substations"]] == list(info.sub_names)
    assert len(api_info["frames"]) == len(frames) == 60
    limits = list(info.thermal_limits)
    for k in [0, 1, 17, 20, 21, 33, 40, 59]:
        tel, upto = frames[k]
        state = get(replay + f"api/state?frame={k}")
        assert state["step"] == tel.step and state["scenario"] == tel.scenario
        for l, line in enumerate(state["lines"]):
            assert line["connected"] == bool(tel.line_status[l])
            assert line["rho"] == pytest.approx(tel.a_or[l] / limits[l], rel=1e-12, abs=1e-15)
        on = [tel.a_or[l] / limits[l] for l in range(len(limits)) if tel.line_status[l]]
        assert state["max_rho"] == pytest.approx(max(on), rel=1e-12)
        recs = [m for t, m in upto if t == "/gridsentry/recommendation"]
        if recs:
            r = recs[-1]
            assert state["recommendation"]["step"] == r.step
            assert state["recommendation"]["telemetry_seq"] == r.telemetry_seq
            assert state["recommendation"]["simulated_max_rho"] == pytest.approx(r.simulated_max_rho)
            assert state["recommendation"]["model_id"] == r.model_id
        events = [m for t, m in upto if t == "/gridsentry/events"]
        api_events = get(replay + f"api/events?frame={k}")
        assert [(e["step"], e["line"], e["duration"], e["detail"]) for e in api_events] == \
            [(e.step, e.line, e.duration, e.detail) for e in events]
        history = get(replay + f"api/history?frame={k}")
        assert [h["step"] for h in history] == [f[0].step for f in frames[: k + 1]]
        # A line the adversary took out and that is still out is drawn as attacked.
        for e in events:
            if e.kind == 2 and not tel.line_status[e.line] and tel.step < e.step + e.duration:
                assert state["lines"][e.line]["reason_out"] == "attack"


@pytest.fixture(scope="module")
def browser():
    if CHROMIUM is None:
        if os.environ.get("CI"):
            pytest.fail("Chromium missing (.ci/run installs Debian's chromium package)")
        pytest.skip("no chromium on this machine (apt-get install chromium)")
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        yield b
        b.close()


def test_browser_replay_shows_the_grid_and_an_attack(recorded, replay, browser):
    messages = read_log(recorded)
    info = next(m for t, m in messages if t == "/gridsentry/grid_info")
    frames = frames_of(messages)
    attack = next(m for t, m in messages if t == "/gridsentry/events" and m.kind == 2)
    frame = next(k for k, (tel, _) in enumerate(frames) if tel.step == attack.step)
    page = browser.new_page(viewport={"width": 1400, "height": 1000})
    page.goto(replay)
    page.wait_for_function("document.body.dataset.frame === '0'")
    names = page.eval_on_selector_all("#diagram g.line", "els => els.map(e => e.dataset.name)")
    assert names == list(info.line_names)
    page.eval_on_selector("#slider", f"s => {{ s.value = {frame}; s.dispatchEvent(new Event('input')); }}")
    page.wait_for_function(f"document.body.dataset.frame === '{frame}'")
    name = info.line_names[attack.line]
    line = page.locator(f'#diagram g.line[data-name="{name}"]')
    assert line.get_attribute("data-connected") == "false"
    assert line.get_attribute("data-reason") == "attack"
    logged = page.locator(f'#events li[data-kind="adversary_trip"][data-step="{attack.step}"]')
    assert logged.count() == 1 and name in logged.inner_text()
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "replay-attack.png"), full_page=True)
    page.close()


def test_browser_follows_the_live_demo(browser, tmp_path):
    p, url = start_console(["demo", "--console", "127.0.0.1:0", "--steps", "40", "--rate", "10",
                            "--adversary", "random", "--record", str(tmp_path), "--json"])
    try:
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        page.goto(url)
        page.wait_for_function("document.querySelectorAll('#diagram g.line').length === 20")
        page.wait_for_function("document.getElementById('rec-panel').dataset.step !== undefined")
        first = int(page.get_attribute("#rec-panel", "data-step"))
        page.wait_for_function(f"Number(document.getElementById('rec-panel').dataset.step) > {first}")
        # An attack shows on the diagram while it lasts, and in the event log.
        page.wait_for_function("document.querySelector('#diagram g.line[data-reason=\"attack\"]') !== null",
                               timeout=30000)
        attacked = page.get_attribute('#diagram g.line[data-reason="attack"]', "data-name")
        logged = page.locator('#events li[data-kind="adversary_trip"]').first
        assert logged.get_attribute("data-line") == attacked
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / "live-attack.png"), full_page=True)
        summary = json.loads(p.stdout.readline())
        # The node's last status reaches the page: its counts are the demo's own.
        page.wait_for_function(f"document.getElementById('status-published').textContent === "
                               f"'{summary['recommendations']}'", timeout=10000)
        page.wait_for_function("document.getElementById('status-state').textContent.endsWith('stopped')",
                               timeout=10000)
        assert page.text_content("#step") == "39"
        page.close()
    finally:
        stop(p)
    # The events the page listed are the log's (read by mcap).
    (log,) = list(tmp_path.glob("*.mcap"))
    trips = [m for t, m in read_log(log) if t == "/gridsentry/events" and m.kind == 2]
    assert summary["attacks"] == len(trips) >= 1
