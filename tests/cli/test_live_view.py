"""``softtripod emulate --live`` and ``softtripod robot ... --live``, run as a user runs them, with
the pages loaded in headless Chromium (driven over the DevTools protocol): the plotted values
update at least 20 times a second and follow the run. Plus the feed's ring (no torn rows, drops
instead of waits) and the flags' refusals."""

import contextlib
import json
import select
import shutil
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from softtripod import scenarios
from softtripod.hardware.live_feed import COLUMNS, LiveFeed
from softtripod.hardware.robot_log import read_robot_log

pytestmark = [pytest.mark.network]

KIT = scenarios.path("robot/kit.toml")
_SCRIPT = Path(sys.executable).with_name("softtripod")
CLI = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "softtripod.cli.main"]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _free_ports(n, kind=socket.SOCK_STREAM):
    socks = [socket.socket(socket.AF_INET, kind) for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


@contextlib.contextmanager
def _process(args, ready_s=30.0, stream="stdout"):
    """Start a command; yield (process, its first line on ``stream``); always ended at the end."""
    proc = subprocess.Popen(CLI + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        pipe = getattr(proc, stream)
        ready, _, _ = select.select([pipe], [], [], ready_s)
        assert ready, f"{args[0]} printed nothing in {ready_s:g} s"
        yield proc, pipe.readline().strip()
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


class _Browser:
    """Headless Chromium on a fixed free DevTools port, driven over its WebSocket protocol."""

    def __init__(self, tmp_path):
        from websockets.sync.client import connect

        self.port = _free_ports(1)[0]
        self.proc = subprocess.Popen(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             "--no-first-run", "--disable-dev-shm-usage", f"--user-data-dir={tmp_path / 'chromium'}",
             f"--remote-debugging-port={self.port}", "--remote-debugging-address=127.0.0.1",
             "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 30.0
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{self.port}/json/list",
                                            timeout=2) as r:
                    pages = [p for p in json.load(r) if p["type"] == "page"]
                if pages:
                    break
            except OSError:
                pass
            assert time.monotonic() < deadline and self.proc.poll() is None, "chromium did not start"
            time.sleep(0.2)
        self._stack = contextlib.ExitStack()
        self.ws = self._stack.enter_context(connect(pages[0]["webSocketDebuggerUrl"],
                                                    max_size=2 ** 24, open_timeout=10))
        self._id = 0

    def call(self, method, **params):
        self._id += 1
        self.ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        deadline = time.monotonic() + 20.0
        while True:
            msg = json.loads(self.ws.recv(timeout=max(0.1, deadline - time.monotonic())))
            if msg.get("id") == self._id:
                assert "error" not in msg, msg
                return msg["result"]

    def evaluate(self, expression):
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        return result["result"].get("value")

    def page_state(self):
        """The page's counters and the latest value of every column (None: '-')."""
        return self.evaluate("""(() => {
            const v = {};
            for (const td of document.querySelectorAll('[id^="v-"]')) {
                const x = td.textContent; v[td.id.slice(2)] = x === '-' ? null : parseFloat(x); }
            const periods = series.period_ms.filter(x => x !== null).sort((a, b) => a - b);
            return {updates: +document.getElementById('updates').textContent,
                    points: times.length, period_p50: periods[periods.length >> 1],
                    recent: times.slice(-60).map((t, j, a) => {
                        const k = times.length - a.length + j;
                        return [t, series.P_y_mm[k], series.P_r_y_mm[k], series.u_1_deg[k],
                                series.period_ms[k], series.compute_us[k]]; }),
                    rate: parseFloat(document.getElementById('rate').textContent),
                    connection: document.getElementById('connection').textContent,
                    plots: document.querySelectorAll('canvas').length, values: v}; })()""")

    def close(self):
        with contextlib.suppress(Exception):
            self._stack.close()
        self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def _watch(browser, url, seconds):
    """Load ``url``; the page's state once it shows a first row, and ``seconds`` later."""
    browser.call("Page.navigate", url=url)
    deadline = time.monotonic() + 30.0
    while True:
        time.sleep(0.5)
        first = browser.page_state()
        if first and first["values"].get("t_s") is not None:
            break
        assert time.monotonic() < deadline, f"{url}: no row shown in 30 s: {first}"
    time.sleep(seconds)
    return first, browser.page_state()


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_live_pages_of_emulate_and_robot_update_in_headless_chromium(tmp_path):
    if CHROMIUM is None:
        pytest.skip("chromium is not installed (apt-get install chromium); .ci/run installs it")
    pytest.importorskip("websockets")
    command_port, data_port = _free_ports(2, socket.SOCK_DGRAM)
    emulate_live, robot_live = _free_ports(2)
    # the browser first: its start-up load on a small machine must not fall on the loop's run
    browser = _Browser(tmp_path)
    with contextlib.ExitStack() as stack:
        stack.callback(browser.close)
        _watch_both(browser, tmp_path, command_port, data_port, emulate_live, robot_live)


def _watch_both(browser, tmp_path, command_port, data_port, emulate_live, robot_live):
    with _process(["emulate", "--protocol", "kit", "--command-port", str(command_port),
                   "--data-port", str(data_port), "--live", "--live-port", str(emulate_live),
                   "--duration", "60"]) as (emu, line):
        info = json.loads(line)
        assert info["live"] == f"http://127.0.0.1:{emulate_live}/"
        with _process(["robot", str(KIT), "--serial", info["serial"], "--natnet", line,
                       "--log", str(tmp_path / "log.csv"), "--duration", "14", "--quiet",
                       "--live", "--live-port", str(robot_live)], stream="stderr") as (robot, said):
            url = f"http://127.0.0.1:{robot_live}/"
            assert said == f"live view: {url}"             # said on stderr before the loop runs
            first, later = _watch(browser, url, 2.0)
            emu_first, emu_later = _watch(browser, info["live"], 2.0)
            assert robot.poll() is None, robot.stderr.read()     # watched while it ran
            assert robot.wait(timeout=60) == 0, robot.stderr.read()
    # the robot's page: eight plots, pushed at least 20 times a second, following the run
    assert first["connection"] == "open" and first["plots"] == 8
    summary = {k: (first[k], later[k]) for k in ("updates", "rate", "points", "connection")}
    assert later["updates"] - first["updates"] >= 20 * 2.0 * 0.9, summary
    assert later["rate"] >= 20.0, summary
    v0, v1 = first["values"], later["values"]
    assert v1["t_s"] > v0["t_s"] + 1.5                              # the loop's clock moved on
    assert -20.0 < v1["P_y_mm"] < 120.0 and v1["P_r_y_mm"] in (31.0, 35.0)   # kit.toml's steps
    assert all(v1[f"board_{i}_deg"] == round(v1[f"board_{i}_deg"]) for i in (1, 2, 3))
    assert 60.0 <= v1["board_1_deg"] <= 180.0
    assert v1["d_hat_y_mm_s2"] is not None                         # the proposed law's estimate
    assert v1["period_ms"] > 0.0 and v1["compute_us"] > 0.0
    # what the page plots is what the loop did: its last 60 points are rows of the run's log
    log = read_robot_log(tmp_path / "log.csv")
    control = log["event"] == "control"
    t_log = log["t_s"][control]
    recent = np.array([[np.nan if x is None else x for x in row] for row in later["recent"]])
    assert len(recent) == 60
    at = np.searchsorted(t_log, recent[:, 0] - 1e-4)
    # the log keeps 6 significant digits, the page's pushes 4 decimals: both roundings allowed
    close = dict(rtol=1e-5, atol=1.5e-4)
    np.testing.assert_allclose(t_log[at], recent[:, 0], **close)    # every cycle, none missed
    np.testing.assert_allclose(log["P_y_mm"][control][at], recent[:, 1], **close)
    np.testing.assert_allclose(log["ref_y_mm"][control][at], recent[:, 2], **close)
    np.testing.assert_allclose(np.degrees(log["u_sent_1_rad"][control][at]), recent[:, 3],
                               rtol=1e-5, atol=1e-3)
    np.testing.assert_allclose(log["period_ms"][control][at], recent[:, 4], **close)
    np.testing.assert_allclose(log["compute_us"][control][at], recent[:, 5], **close)
    assert np.all(np.diff(at) == 1)                                    # consecutive cycles
    # the emulator's page: the plant's P and the bytes it received; no reference, no d-hat there
    assert emu_later["updates"] - emu_first["updates"] >= 20 * 2.0 * 0.9, (emu_first, emu_later)
    e1 = emu_later["values"]
    assert e1["t_s"] > emu_first["values"]["t_s"] + 1.5
    assert -20.0 < e1["P_y_mm"] < 120.0 and e1["P_r_y_mm"] is None and e1["d_hat_x_mm_s2"] is None
    assert e1["board_1_deg"] is not None


@pytest.mark.timeout(60)
def test_robot_and_emulate_refuse_a_non_loopback_live_host_before_starting(tmp_path):
    for args in (["robot", str(KIT), "--live", "--live-host", "0.0.0.0", "--duration", "1"],
                 ["emulate", "--live", "--live-host", "0.0.0.0", "--duration", "1"]):
        proc = subprocess.run(CLI + args, capture_output=True, text=True, timeout=60,
                              cwd=tmp_path)
        assert proc.returncode == 1 and proc.stdout == ""
        assert proc.stderr.count("\n") == 1 and "--live-allow-remote" in proc.stderr, proc.stderr
    assert not (tmp_path / "robot_kit_log.csv").exists()


@pytest.mark.timeout(60)
def test_emulate_live_port_in_use_is_one_line_naming_the_flag():
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        proc = subprocess.run(CLI + ["emulate", "--command-port", "0", "--data-port", "0",
                                     "--live", "--live-port", str(port), "--duration", "1"],
                              capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"softtripod emulate: error: live view port 127.0.0.1:{port} is already in use; "
        "choose another with --live-port (0 = any free port)"]


def test_feed_keeps_the_newest_rows_and_never_returns_a_torn_one():
    feed = LiveFeed(capacity=64)
    assert feed.read(0) [1].shape == (0, len(COLUMNS))
    stop = threading.Event()

    def writer():
        k = 0
        while not stop.is_set():
            v = float(k)   # every value of row k is k: a torn row mixes two
            feed.publish(v, [v] * 3, [v] * 3, np.radians([v] * 3), [v] * 3, [v] * 3, v * 1e-3,
                         v * 1e-6)
            k += 1

    thread = threading.Thread(target=writer)
    thread.start()
    try:
        since, seen, reads = 0, [], 0
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            since, rows = feed.read(since)
            reads += 1
            if rows.size:
                np.testing.assert_allclose(rows, rows[:, :1] * np.ones((1, len(COLUMNS))),
                                           rtol=1e-12, atol=1e-9)
                seen.extend(rows[:, 0])
    finally:
        stop.set()
        thread.join()
    seen = np.asarray(seen)
    assert reads > 10 and seen.size > 0 and np.all(np.diff(seen) > 0)   # in order, no repeats
    assert feed.written > seen.size           # the writer went on: rows were dropped, not waited
    # a late reader gets the newest capacity - 1 rows
    end, rows = feed.read(0)
    assert end == feed.written and len(rows) == 63 and rows[-1, 0] == feed.written - 1
    _, newest = feed.read(0, limit=5)
    np.testing.assert_array_equal(newest[:, 0], np.arange(feed.written - 5, feed.written))


def test_feed_publish_allocates_nothing_and_takes_microseconds():
    feed = LiveFeed()
    P, u, b, d = np.ones(3), np.zeros(3), np.full(3, 93.0), np.zeros(3)
    n = 5000
    start = time.perf_counter()
    for k in range(n):
        feed.publish(k * 1e-3, P, P, u, b, d, 0.008, 2e-5)
    per_call_us = (time.perf_counter() - start) / n * 1e6
    assert feed.written == n
    assert per_call_us < 20.0, per_call_us      # measured about 2 us on the 2-core machine
    end, rows = feed.read(n - 1)
    assert rows[0, COLUMNS.index("board_2_deg")] == 93.0
    assert rows[0, COLUMNS.index("period_ms")] == pytest.approx(8.0)
    assert rows[0, COLUMNS.index("compute_us")] == pytest.approx(20.0)


@pytest.mark.parametrize("kind", ["proposed", "pid", "smc", "adrc"])
def test_controller_diagnostic_is_one_entry_of_diagnostics(kind):
    """What the live view takes every cycle (one signal, cheaply) equals the full record's."""
    from softtripod.control.factory import build_controller
    from softtripod.simulation.nominal_plant import synthetic_model

    ctrl = build_controller({"kind": kind, "settling_time_s": 0.4}, synthetic_model(), 120.0)
    assert ctrl.diagnostic("d_hat") is None                      # before reset
    ref = np.zeros((3, 3))
    for run in range(2):                                        # a reset binds new records
        ctrl.reset(np.zeros(3), 0.0, np.zeros(3))
        for k in range(1, 30):
            ctrl.step(np.array([0.1, 32.7 + 0.05 * k * (run + 1), 0.0]), k / 120.0,
                      ref + [[0.0, 33.0, 0.0], [0, 0, 0], [0, 0, 0]], np.zeros(3))
            full = ctrl.diagnostics()
            for name, value in full.items():
                np.testing.assert_array_equal(ctrl.diagnostic(name), value)
        assert ctrl.diagnostic("no such signal") is None
        d = ctrl.diagnostic("P_hat")
        d += 1.0                                                 # a copy: the state is untouched
        np.testing.assert_array_equal(ctrl.diagnostic("P_hat"), full["P_hat"])
