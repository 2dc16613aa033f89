"""Timing of the real-time robot loop against the emulated robot, at 120 Hz and 500 Hz.

The emulated robot runs in its own process (``softtripod emulate``), as a real capture system and
board would, so that its threads do not share this process's interpreter lock. For each capture
rate, in the same run and against the same emulator:

* the bare stream: a NatNet client that only reads frames (no control, no servo writes); its
  inter-frame jitter is what the capture stream itself delivers on this machine;
* the loop: ``run_robot`` with the paper's compensating controller (kit protocol over a pty,
  nominal plant), paced by the same capture stream;
* the loop with the live view (``softtripod robot --live``): the same run publishing every cycle
  to a :class:`~softtripod.hardware.live_feed.LiveFeed` served by a
  :class:`~softtripod.viz.live_server.LiveServer`, with one viewer connected in its own process
  (as a browser is) reading the 25 Hz pushes.

Printed: period p50, jitter p50/p99/max (jitter = |period - median period|), controller compute
time p50/p99 per cycle, the ratio of the loop's jitter p99 to the bare stream's (the comparison:
what the loop adds on top of its input), compute p99 as a share of the period, and what the live
view adds: its publish time per cycle and the p99 of compute + publish against the p99 compute of
the run without it. Run as ``python benchmarks/bench_robot_loop.py [--duration S]`` (the live
rows need the ``live`` extra). The emulator streams by unicast here, as in the earlier figures.
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from softtripod.config import from_dict
from softtripod.hardware.config import RobotConfig
from softtripod.hardware.natnet import NatNetClient, NatNetClientConfig
from softtripod.hardware.robot_loop import run_robot, timing_figures

CONTROLLER = {"kind": "proposed", "settling_time_s": 0.4,
              "differentiator": {"method": "high-gain", "epsilon": 0.01}}


def start_emulator(rate_hz: float):
    """``softtripod emulate`` in a subprocess; returns (process, endpoints)."""
    proc = subprocess.Popen([sys.executable, "-m", "softtripod.cli.main", "emulate", "--protocol",
                             "kit", "--rate-hz", str(rate_hz), "--command-port", "0",
                             "--data-port", "0", "--unicast"], stdout=subprocess.PIPE, text=True)
    return proc, json.loads(proc.stdout.readline())


def bare_stream(endpoints: dict, duration_s: float) -> dict:
    """Jitter of the frames as a client that does nothing else receives them."""
    nat = endpoints["natnet"]
    cfg = NatNetClientConfig(server_address=nat["address"], command_port=nat["command_port"],
                             data_port=nat["data_port"])
    times = []
    with NatNetClient(cfg) as client:
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            frame = client.read_frame(0.1)
            if frame is not None:
                times.append(frame.receive_time_s)
    return timing_figures(np.diff(times), [])


_VIEWER = '''
import sys, time
from websockets.sync.client import connect
with connect(sys.argv[1], max_size=2 ** 24) as ws:
    ws.recv()
    print("ready", flush=True)
    n = 0
    end = time.monotonic() + float(sys.argv[2])
    while time.monotonic() < end:
        ws.recv(timeout=5)
        n += 1
    print(n, flush=True)
'''


def loop_run(endpoints: dict, duration_s: float, rate_hz: float, log: Path,
             live: bool = False) -> dict:
    nat = endpoints["natnet"]
    tables = {"servo": {"protocol": "kit", "endpoint": endpoints["serial"]},
              "mocap": {"server_address": nat["address"], "local_address": nat["address"],
                        "command_port": nat["command_port"], "data_port": nat["data_port"]}}
    cfg = from_dict(RobotConfig, {
        "model": "synthetic", "controller": CONTROLLER, **tables,
        "loop": {"rate_hz": rate_hz, "duration_s": duration_s, "log_path": str(log),
                 "status_interval_s": 0.0},
        "reference": {"kind": "step", "relative": True,                       # 3 mm down at 0.5 s
                      "steps": [{"time_s": 0.5, "point_mm": [0.0, -3.0, 0.0]}]}})
    if not live:
        summary = run_robot(cfg, status_stream=None, handle_signals=False)
        return {**summary.timing, "cycles": summary.cycles,
                "final_error_mm": summary.final_error_mm}
    from softtripod.hardware.live_feed import LiveFeed
    from softtripod.viz.live_server import LiveServer

    feed = LiveFeed()
    with LiveServer(feed, port=0) as server:
        viewer = subprocess.Popen([sys.executable, "-c", _VIEWER,
                                   server.url.replace("http", "ws") + "stream",
                                   str(duration_s + 1.0)], stdout=subprocess.PIPE, text=True)
        assert viewer.stdout.readline().strip() == "ready"
        summary = run_robot(cfg, status_stream=None, handle_signals=False, live_feed=feed)
        updates = int(viewer.stdout.readline() or 0)
        viewer.wait(timeout=10)
    return {**summary.timing, "cycles": summary.cycles, "final_error_mm": summary.final_error_mm,
            "viewer_updates_per_s": updates / (duration_s + 1.0)}


def _median(runs: list[dict]) -> dict:
    """Each figure's median over repeated runs."""
    return {key: float(np.median([r[key] for r in runs])) for key in runs[0]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=5.0, help="seconds per measurement (5)")
    parser.add_argument("--rates", type=float, nargs="+", default=[120.0, 500.0],
                        help="capture rates, Hz (120 500)")
    parser.add_argument("--repeat", type=int, default=1,
                        help="loop / loop + live pairs per rate, run alternately (1); the figures "
                             "printed are the medians over the pairs, each pair also printed")
    args = parser.parse_args()
    print(f"robot loop timing, {args.duration:g} s per measurement (machine may be loaded)")
    header = (f"{'rate':>6} {'what':<12} {'period p50':>11} {'jit p50':>8} {'jit p99':>8} "
              f"{'jit max':>8} {'comp p50':>9} {'comp p99':>9}")
    print(header)
    with tempfile.TemporaryDirectory() as tmp:
        for rate in args.rates:
            proc, endpoints = start_emulator(rate)
            try:
                bare = bare_stream(endpoints, args.duration)
                loops, lives = [], []
                for k in range(args.repeat):
                    # alternate, so that a change of the machine's load hits both alike
                    loops.append(loop_run(endpoints, args.duration, rate,
                                          Path(tmp) / f"log{rate:g}-{k}.csv"))
                    lives.append(loop_run(endpoints, args.duration, rate,
                                          Path(tmp) / f"live{rate:g}-{k}.csv", live=True))
                    if args.repeat > 1:
                        print(f"{rate:5.0f}Hz pair {k + 1}: jitter p99 "
                              f"{loops[-1]['jitter_p99_ms']:.3f} ms without live, "
                              f"{lives[-1]['jitter_p99_ms']:.3f} ms with; compute p99 "
                              f"{loops[-1]['compute_p99_us']:.1f} us without, compute + publish "
                              f"p99 {lives[-1]['compute_and_publish_p99_us']:.1f} us with",
                              flush=True)
                loop, live = _median(loops), _median(lives)
            finally:
                proc.send_signal(signal.SIGTERM)
                proc.wait(timeout=10)
            for name, fig in (("bare stream", bare), ("loop", loop), ("loop + live", live)):
                comp = (f"{fig['compute_p50_us']:7.1f}us {fig['compute_p99_us']:7.1f}us"
                        if name != "bare stream" else f"{'-':>9} {'-':>9}")
                print(f"{rate:5.0f}Hz {name:<12} {fig['period_p50_ms']:9.3f}ms "
                      f"{fig['jitter_p50_ms']:6.3f}ms {fig['jitter_p99_ms']:6.3f}ms "
                      f"{fig['jitter_max_ms']:6.3f}ms {comp}")
            ratio = loop["jitter_p99_ms"] / bare["jitter_p99_ms"] if bare["jitter_p99_ms"] > 0 else float("nan")
            share = loop["compute_p99_us"] * 1e-3 / loop["period_p50_ms"]
            print(f"{rate:5.0f}Hz loop rate {loop['rate_hz']:.1f} Hz over {loop['cycles']} cycles; "
                  f"jitter p99 ratio loop/bare stream = {ratio:.2f}; "
                  f"compute p99 = {100 * share:.1f}% of the period; "
                  f"final |e| {loop['final_error_mm']:.2f} mm")
            added = live["compute_and_publish_p99_us"] - loop["compute_p99_us"]
            print(f"{rate:5.0f}Hz loop + live rate {live['rate_hz']:.1f} Hz over {live['cycles']} "
                  f"cycles; final |e| {live['final_error_mm']:.2f} mm")
            print(f"{rate:5.0f}Hz live view: publish p50 {live['publish_p50_us']:.1f} us, p99 "
                  f"{live['publish_p99_us']:.1f} us; compute + publish p99 "
                  f"{live['compute_and_publish_p99_us']:.1f} us vs compute p99 without live "
                  f"{loop['compute_p99_us']:.1f} us: {added:+.1f} us; jitter p99 "
                  f"{live['jitter_p99_ms']:.3f} ms with live vs {loop['jitter_p99_ms']:.3f} ms "
                  f"without (ratio {live['jitter_p99_ms'] / loop['jitter_p99_ms']:.2f}); viewer "
                  f"got {live['viewer_updates_per_s']:.1f} updates/s")


if __name__ == "__main__":
    main()
