"""The real-time robot loop: motion-capture frames in, controller, safe servo commands out.

One control cycle per motion-capture frame (``pacing = "mocap"``), or at a fixed rate with the
newest frame (``pacing = "timer"``):

1. the frame's P (mm, robot frame) and its capture time ``t = receive time - latency`` (s from the
   first frame);
2. ``u_applied`` from the servo replica at ``t`` (:mod:`softtripod.hardware.replica`; NOTES.md
   erratum 8: the uncertainty estimate (9) must subtract B u at the measurement's time);
3. ``u = controller.step(P, t, ref(t), u_applied)`` (the paper's law (10) or a baseline, unchanged
   from simulation);
4. ``driver.send(u)`` (limits, rate, whole degrees), the replica records the command, the log
   gets one flushed row, the status line is refreshed.

Capture watchdog: no frame for ``mocap_timeout_s`` is a loss. The loop stops commanding (the
driver's own watchdog then holds the last command and reports its stall), logs a "loss" row,
reports on the status stream, and either waits for frames and resumes (resetting the controller,
whose differentiator cannot bridge the gap) or stops, as configured. Every exit path (duration,
stop event, SIGINT/SIGTERM, loss, an exception) closes the driver, which ramps to the safe pose.

Servo faults stop the loop too: a failed write (the link is gone: "serial_link") and, on the
MegaPi, more than ``max_unanswered`` commands in a row without the board's reply
("board_silent"; a warning from :data:`UNANSWERED_WARNING` on). The final status line and the
summary say whether the safe pose was actually written (``safe_pose_sent``), how many writes
failed, and the capture client's rejection counters and last error.

Nothing is written to the log before the devices are open and the first frame has arrived: a
wrong serial port or a silent server leaves an existing log untouched.
"""

from __future__ import annotations

import dataclasses
import math
import signal
import sys
import threading
import time
from typing import IO, Callable

import numpy as np

from ..config import from_dict
from ..errors import ConfigError, HardwareTimeout
from .config import RobotConfig
from .replica import ServoReplica
from .robot_log import RobotLog, check_log_path
from .servo_driver import SerialLinkError, ServoDriver

__all__ = ["LoopSummary", "RobotLoop", "run_robot", "timing_figures",
           "check_link_budget", "FAILED_STOPS", "UNANSWERED_WARNING"]

#: How long the loop waits for the very first frame, s.
STARTUP_TIMEOUT_S = 3.0
#: MegaPi: commands in a row without a reply after which the status line warns.
UNANSWERED_WARNING = 20
#: Stop reasons after which the run counts as failed (the CLI exits 1).
FAILED_STOPS = ("mocap_loss", "serial_link", "board_silent", "error")


def timing_figures(periods_s, compute_s) -> dict[str, float]:
    """Loop timing statistics: period, jitter (|period - median period|) and compute time.

    Parameters
    ----------
    periods_s : array_like
        Intervals between consecutive control cycles, s.
    compute_s : array_like
        Controller step durations, s.

    Returns
    -------
    dict
        ``rate_hz``, ``period_p50_ms``, ``jitter_p50_ms``, ``jitter_p99_ms``, ``jitter_max_ms``,
        ``compute_p50_us``, ``compute_p99_us`` (NaN when there are no samples).
    """
    p = np.asarray(periods_s, dtype=float)
    c = np.asarray(compute_s, dtype=float)
    nan = math.nan
    out = {"rate_hz": nan, "period_p50_ms": nan, "jitter_p50_ms": nan, "jitter_p99_ms": nan,
           "jitter_max_ms": nan, "compute_p50_us": nan, "compute_p99_us": nan}
    if p.size:
        med = float(np.median(p))
        jitter = np.abs(p - med)
        out.update(rate_hz=1.0 / float(np.mean(p)) if np.mean(p) > 0 else nan,
                   period_p50_ms=med * 1e3,
                   jitter_p50_ms=float(np.percentile(jitter, 50)) * 1e3,
                   jitter_p99_ms=float(np.percentile(jitter, 99)) * 1e3,
                   jitter_max_ms=float(jitter.max()) * 1e3)
    if c.size:
        out.update(compute_p50_us=float(np.percentile(c, 50)) * 1e6,
                   compute_p99_us=float(np.percentile(c, 99)) * 1e6)
    return out


@dataclasses.dataclass
class LoopSummary:
    """What a run of the loop did.

    Parameters
    ----------
    cycles : int
        Control cycles run.
    duration_s : float
        Wall time from the first frame to the stop, s.
    stop_reason : str
        "duration"; "signal" (SIGINT/SIGTERM, from :func:`run_robot`) or "stop_event" (the
        caller's event); "mocap_loss"; "serial_link" (a servo write failed); "board_silent"
        (MegaPi replies missing past ``max_unanswered``); "error" (an exception).
    mocap_losses : int
        Times the capture watchdog declared a loss.
    resumes : int
        Times control resumed after a loss.
    driver_stalls : int
        Times the driver's watchdog held the servos.
    frames_skipped : int
        Frames ignored as stale, duplicated or out of order.
    final_error_mm : float
        |P_r - P| at the last cycle, mm.
    timing : dict
        :func:`timing_figures` of the run.
    log_path : str
        The CSV log ("" if none).
    safe_pose_sent : bool
        Whether the ramp to the safe pose was written without error at the end.
    last_board_deg : list of float or None
        Board degrees of the last frame written without error.
    driver_write_failures : int
        Servo writes that failed (loop, watchdog or closing ramp).
    driver_error : str or None
        Why the first servo write failed.
    replies_missing : int
        MegaPi: commands whose replies never arrived (0 for the kit).
    mocap : dict
        The capture client's counters (``packets_rejected``, ``frames_rejected``,
        ``rejections`` by reason, ...) and ``last_error``.
    """

    cycles: int = 0
    duration_s: float = 0.0
    stop_reason: str = ""
    mocap_losses: int = 0
    resumes: int = 0
    driver_stalls: int = 0
    frames_skipped: int = 0
    final_error_mm: float = math.nan
    timing: dict = dataclasses.field(default_factory=dict)
    log_path: str = ""
    safe_pose_sent: bool = False
    last_board_deg: list | None = None
    driver_write_failures: int = 0
    driver_error: str | None = None
    replies_missing: int = 0
    mocap: dict = dataclasses.field(default_factory=dict)


class RobotLoop:
    """The control loop over any frame source, controller and servo driver.

    Parameters
    ----------
    controller : softtripod.control.base.Controller
        Reset at the first frame (and after each loss); stepped once per cycle.
    driver : ServoDriver
        An unopened driver; the loop opens it (safe pose) and always closes it (safe pose).
    source : object
        Motion capture with ``read_frame(timeout_s) -> frame | None``; a frame has ``P_mm`` (3,),
        ``frame_number``, ``receive_time_s`` (time.monotonic) and ``latency_s`` (or None)
        (:class:`softtripod.hardware.natnet.NatNetClient`).
    reference : callable
        ``reference(P0_mm) -> Reference``, called with the first measured P (mm).
    config : LoopConfig
        Pacing, capture watchdog and logging.
    replica : ServoReplica
        Estimates the applied angles at capture times.
    status_stream : file-like or None
        Where the live status line goes (None: nowhere).
    live_feed : LiveFeed or None
        Gets one row per control cycle for the live view
        (:mod:`softtripod.hardware.live_feed`: written without a lock, never waits for readers).

    Attributes
    ----------
    stop_cause : str
        The stop reason reported when the stop event is set ("stop_event"; :func:`run_robot`'s
        signal handler sets "signal" first).
    """

    def __init__(self, controller, driver: ServoDriver, source, reference: Callable, config,
                 replica: ServoReplica, status_stream: IO[str] | None = None,
                 live_feed=None):
        self.stop_cause = "stop_event"
        self.controller = controller
        self.driver = driver
        self.source = source
        self.reference = reference
        self.config = config
        self.replica = replica
        self.status_stream = status_stream
        self.live_feed = live_feed
        self.summary = None

    # ----------------------------------------------------------------- helpers
    def _status(self, text: str, final: bool = False) -> None:
        stream = self.status_stream
        if stream is None:
            return
        tty = getattr(stream, "isatty", lambda: False)()
        stream.write(("\r" + text.ljust(100) if tty else text) + ("\n" if final or not tty else ""))
        stream.flush()

    def _capture_time(self, frame) -> float:
        latency = frame.latency_s if getattr(frame, "latency_s", None) is not None \
            else self.config.capture_latency_s
        return float(frame.receive_time_s) - float(latency)

    def _newest(self, timeout_s: float):
        """Block up to ``timeout_s`` for one frame, then take any newer ones already queued."""
        frame = self.source.read_frame(timeout_s)
        if frame is None:
            return None
        while True:
            newer = self.source.read_frame(0.0)
            if newer is None:
                return frame
            self.summary.frames_skipped += 1
            frame = newer

    def _warm_up(self, steps: int = 5) -> None:
        """Step the controller and the servo replica on dummy data before the servos move.

        Compiled kernels (numba) compile at their first call, which can take a second: done inside
        the loop, that first cycle would stall the servos. The controller is reset again at the
        first real frame (and so is the replica), so the dummy data leave no trace.
        """
        dt = 1.0 / self.config.rate_hz
        y = np.zeros(3)
        self.controller.reset(y, 0.0, np.zeros(3))
        ref = np.zeros((3, 3))
        for k in range(1, steps + 1):
            self.controller.step(y, k * dt, ref, np.zeros(3))
        self.replica.reset(np.zeros(3), 0.0)
        self.replica.command(np.zeros(3), 0.0)
        self.replica.applied_at(dt)

    # ----------------------------------------------------------------- run
    def run(self, stop_event: threading.Event | None = None) -> LoopSummary:
        """Run until the duration elapses, ``stop_event`` is set, capture is lost for good or
        the servo link fails.

        The driver is opened and the first frame awaited before the log is created.

        Parameters
        ----------
        stop_event : threading.Event or None
            Set it (from a signal handler or another thread) for a clean stop.

        Returns
        -------
        LoopSummary

        Raises
        ------
        SerialLinkError
            The servo endpoint cannot be opened (the log is not touched).
        HardwareTimeout
            No frame arrives within 3 s of the start (the log is not touched).
        DataFileError
            The log cannot be created.
        """
        cfg = self.config
        stop_event = stop_event or threading.Event()
        self.summary = summary = LoopSummary(log_path=cfg.log_path)
        log = None
        st = None
        try:
            self._warm_up()
            st = self._start()
            # Only now, with the board open and the capture streaming, is the log (re)written.
            st.log = log = RobotLog(cfg.log_path).open() if cfg.log_path else None
            while True:
                reason = self._stop_reason(st, stop_event) or self._servo_fault(st)
                if reason:
                    summary.stop_reason = reason
                    break
                frame = self._newest(self._pace(st, stop_event))
                now = time.monotonic()
                if frame is None or frame.frame_number == st.last_frame_no:
                    if frame is not None:
                        summary.frames_skipped += 1
                    reason = self._on_gap(st, now)
                    if reason:
                        summary.stop_reason = reason
                        break
                else:
                    self._on_frame(st, frame, now)
            summary.duration_s = time.monotonic() - st.start_wall
        except BaseException:
            summary.stop_reason = "error"
            raise
        finally:
            self.driver.close()
            if log:
                log.close()
            self._fill_summary(st)
        self._status(self._final_line(), final=True)
        return summary

    def _fill_summary(self, st) -> None:
        summary, driver = self.summary, self.driver
        summary.driver_stalls = driver.watchdog_trips
        summary.timing = timing_figures(st.periods if st else [], st.computes if st else [])
        if self.live_feed is not None:
            # what publishing to the live view took per cycle, on top of the compute time
            pub = np.asarray(st.publishes if st else [], dtype=float)
            work = pub + np.asarray(st.computes[:pub.size] if st else [], dtype=float)
            summary.timing.update(
                publish_p50_us=float(np.percentile(pub, 50)) * 1e6 if pub.size else math.nan,
                publish_p99_us=float(np.percentile(pub, 99)) * 1e6 if pub.size else math.nan,
                compute_and_publish_p99_us=float(np.percentile(work, 99)) * 1e6
                if work.size else math.nan)
        summary.safe_pose_sent = bool(driver.safe_pose_sent)
        summary.last_board_deg = driver.last_written_deg
        summary.driver_write_failures = driver.write_failures
        summary.driver_error = driver.link_error
        summary.replies_missing = driver.replies_missing
        counters = getattr(self.source, "counters", None)
        if callable(counters):
            summary.mocap = {**counters(), "last_error": getattr(self.source, "last_error", None)}

    def _final_line(self) -> str:
        """The end-of-run status line: what ran, and what was and was not sent to the servos."""
        s, fig = self.summary, self.summary.timing
        text = (f"stopped ({s.stop_reason}) after {s.cycles} cycles, {s.duration_s:.2f} s: rate "
                f"{fig['rate_hz']:.1f} Hz, jitter p99 {fig['jitter_p99_ms']:.2f} ms, compute p99 "
                f"{fig['compute_p99_us']:.0f} us, final |e| {s.final_error_mm:.2f} mm")
        if s.safe_pose_sent and s.replies_missing:
            # written to a MegaPi that stopped answering: nothing says it arrived
            text += "; safe pose written but not acknowledged by the board"
        elif s.safe_pose_sent:
            text += "; servos at the safe pose"
        else:
            last = "none" if s.last_board_deg is None else \
                "(" + ", ".join(f"{v:g}" for v in s.last_board_deg) + ") board deg"
            text += (f"; safe pose NOT sent ({s.driver_error or 'the servo link failed'}); last "
                     f"command written: {last}")
        if s.driver_write_failures or s.driver_stalls:
            text += f"; servo writes failed: {s.driver_write_failures}, stalls: {s.driver_stalls}"
        if s.replies_missing:
            text += f"; board replies missing for {s.replies_missing} commands"
        m = s.mocap
        if m.get("packets_rejected") or m.get("frames_rejected"):
            text += (f"; capture rejected {m['packets_rejected']} packets and "
                     f"{m['frames_rejected']} frames {m.get('rejections', {})}, last: "
                     f"{m.get('last_error')}")
        return text

    def _start(self) -> "_LoopState":
        """Servos to the safe pose, first frame, controller and replica reset at t = 0."""
        u0 = self.driver.open()
        frame = self._newest(STARTUP_TIMEOUT_S)
        if frame is None:
            raise HardwareTimeout(f"no motion-capture frame within {STARTUP_TIMEOUT_S} s of the start")
        P = np.asarray(frame.P_mm, dtype=float)
        self.replica.reset(u0, 0.0)
        self.controller.reset(P, 0.0, u0)
        now = time.monotonic()
        return _LoopState(log=None, reference=self.reference(P), clock0=self._capture_time(frame),
                          start_wall=now, last_frame_no=frame.frame_number, last_frame_wall=now,
                          next_status=now, next_tick=now)

    def _stop_reason(self, st: "_LoopState", stop_event: threading.Event) -> str:
        if stop_event.is_set():
            return self.stop_cause
        duration = self.config.duration_s
        if duration is not None and time.monotonic() - st.start_wall >= duration:
            return "duration"
        return ""

    def _servo_fault(self, st: "_LoopState") -> str:
        """"serial_link" once a servo write failed, "board_silent" once the MegaPi stopped
        answering; "" otherwise (warns once from :data:`UNANSWERED_WARNING` unanswered)."""
        driver = self.driver
        if driver.link_error is not None:
            self._status(f"servo link lost: {driver.link_error}; stopping", final=True)
            return "serial_link"
        if driver.board_silent:
            self._status(f"servo board silent: {driver.unanswered} commands without a reply "
                         f"(limit {driver.config.max_unanswered}); stopping", final=True)
            return "board_silent"
        if driver.config.protocol == "megapi" and driver.unanswered >= UNANSWERED_WARNING \
                and not st.warned_unanswered:
            st.warned_unanswered = True
            self._status(f"servo board: {driver.unanswered} commands without a reply; the loop "
                         f"stops at {driver.config.max_unanswered}", final=True)
        return ""

    def _pace(self, st: "_LoopState", stop_event: threading.Event) -> float:
        """Timer pacing: sleep to the next tick, then only take frames already there (wait 0)."""
        cfg = self.config
        if cfg.pacing != "timer":
            return min(cfg.mocap_timeout_s, 0.05)
        period_s = 1.0 / cfg.rate_hz
        st.next_tick += period_s
        delay = st.next_tick - time.monotonic()
        if delay > 0:
            stop_event.wait(delay)
        elif delay < -period_s:
            st.next_tick = time.monotonic()  # fell behind: do not burst to catch up
        return 0.0

    def _on_gap(self, st: "_LoopState", now: float) -> str:
        """No new frame: declare a loss after ``mocap_timeout_s``; return a stop reason or ""."""
        cfg, summary = self.config, self.summary
        if not st.in_loss and now - st.last_frame_wall > cfg.mocap_timeout_s:
            st.in_loss, st.loss_start = True, now
            summary.mocap_losses += 1
            if st.log:
                st.log.write(st.cycle, "loss", now - st.clock0, -1)
            self._status(f"motion capture lost: no frame for {now - st.last_frame_wall:.3f} s; "
                         "holding the servos", final=True)
            if cfg.on_mocap_loss == "stop":
                return "mocap_loss"
        if st.in_loss and cfg.give_up_s > 0 and now - st.loss_start > cfg.give_up_s:
            self._status(f"motion capture lost for {now - st.loss_start:.2f} s: stopping", final=True)
            return "mocap_loss"
        return ""

    def _on_frame(self, st: "_LoopState", frame, now: float) -> None:
        """A new frame: resume after a loss (controller reset), or run one control cycle."""
        st.last_frame_wall = now
        t = self._capture_time(frame) - st.clock0
        if t <= st.last_t:
            self.summary.frames_skipped += 1
            return
        st.last_frame_no = frame.frame_number
        P = np.asarray(frame.P_mm, dtype=float)
        if st.in_loss:
            st.in_loss = False
            self.summary.resumes += 1
            self._status(f"motion capture back after {now - st.loss_start:.3f} s; resuming",
                         final=True)
            u_now = self.replica.applied_at(t)
            self.controller.reset(P, t, u_now)
            st.last_t, st.last_cycle_wall = t, None
            if st.log:
                st.log.write(st.cycle, "resume", t, frame.frame_number, P=P, u_applied=u_now)
            return
        self._control_cycle(st, frame, t, P, now)

    def _control_cycle(self, st: "_LoopState", frame, t: float, P: np.ndarray, now: float) -> None:
        u_applied = self.replica.applied_at(t)
        ref = np.asarray(st.reference.evaluate(t), dtype=float)
        c0 = time.perf_counter_ns()
        u_cmd = self.controller.step(P, t, ref, u_applied)
        compute = (time.perf_counter_ns() - c0) * 1e-9
        try:
            u_sent = self.driver.send(u_cmd)
        except (SerialLinkError, HardwareTimeout):
            return  # counted by the driver; the next pass of the loop stops on it

        self.replica.command(u_sent, time.monotonic() - st.clock0)
        error = float(np.linalg.norm(ref[0] - P))
        period = math.nan if st.last_cycle_wall is None else now - st.last_cycle_wall
        if st.last_cycle_wall is not None:
            st.periods.append(period)
        st.computes.append(compute)
        st.last_cycle_wall, st.last_t = now, t
        if st.log:
            st.log.write(st.cycle, "control", t, frame.frame_number, P=P, ref=ref[0], u_cmd=u_cmd,
                         u_sent=u_sent, u_applied=u_applied, error_mm=error,
                         compute_us=compute * 1e6, period_ms=period * 1e3)
        feed = self.live_feed
        if feed is not None:
            p0 = time.perf_counter_ns()
            feed.publish(t, P, ref[0], u_sent, self.driver.written_board,
                         self.controller.diagnostic("d_hat"), period, compute)
            st.publishes.append((time.perf_counter_ns() - p0) * 1e-9)
        st.cycle += 1
        self.summary.cycles = st.cycle
        self.summary.final_error_mm = error
        # The first status line waits for the first period: a rate needs two cycles.
        if self.config.status_interval_s > 0 and st.periods and now >= st.next_status:
            st.next_status = now + self.config.status_interval_s
            fig = timing_figures(st.periods[-500:], st.computes[-500:])
            self._status(f"t {t:7.2f} s | rate {fig['rate_hz']:6.1f} Hz | jitter p50 "
                         f"{fig['jitter_p50_ms']:.2f} p99 {fig['jitter_p99_ms']:.2f} ms | "
                         f"|e| {error:6.2f} mm | losses {self.summary.mocap_losses} | "
                         f"stalls {self.driver.watchdog_trips}")


@dataclasses.dataclass
class _LoopState:
    """Mutable state of one run of :class:`RobotLoop` (times: monotonic s unless said)."""

    log: RobotLog | None
    reference: object
    clock0: float                     # capture time of the first frame: t = 0
    start_wall: float
    last_frame_no: int
    last_frame_wall: float
    next_status: float
    next_tick: float
    last_t: float = 0.0               # capture time of the last control cycle, s from clock0
    last_cycle_wall: float | None = None
    in_loss: bool = False
    loss_start: float = 0.0
    warned_unanswered: bool = False
    cycle: int = 0
    periods: list = dataclasses.field(default_factory=list)
    computes: list = dataclasses.field(default_factory=list)
    publishes: list = dataclasses.field(default_factory=list)   # live-view publish times, s


def check_link_budget(servo, rate_hz: float) -> float:
    """Share of the serial link one command per cycle takes; above 1 the board cannot keep up.

    A UART byte is 10 bits (start, 8 data, stop): the MegaPi's 27-byte command at 115200 baud
    allows at most about 426 commands per second, the kit's 4-byte frame about 2880.

    Parameters
    ----------
    servo : ServoDriverConfig
        Protocol and baud rate.
    rate_hz : float
        Commands per second, Hz.

    Returns
    -------
    float
        The link's load (bytes per second sent / bytes per second available).

    Raises
    ------
    ConfigError
        The load exceeds 1 (names ``loop.rate_hz``).
    """
    frame = len(servo.board_protocol().encode([90.0, 90.0, 90.0]))
    load = rate_hz * frame * 10.0 / servo.baudrate
    if load > 1.0:
        raise ConfigError(
            f"'loop.rate_hz' = {rate_hz:g} needs {rate_hz * frame:.0f} bytes/s on the servo link, "
            f"more than {servo.baudrate / 10:.0f} at {servo.baudrate} baud ({servo.protocol}: "
            f"{frame} bytes per command); lower the rate")
    return load


def _load_model(spec: str):
    from ..model.nominal import NominalModel

    if spec == "paper":
        return NominalModel.paper()
    if spec == "synthetic":
        from ..simulation.nominal_plant import synthetic_model

        return synthetic_model()
    return NominalModel.load(spec)


def run_robot(config: RobotConfig, stop_event: threading.Event | None = None,
              status_stream: IO[str] | None = sys.stderr, handle_signals: bool = True,
              log_path: str | None = None, duration_s: float | None = None,
              live_feed=None, controller=None) -> LoopSummary:
    """Run the configured controller on the configured robot (or emulator) until stopped.

    Parameters
    ----------
    config : RobotConfig
        The whole robot file (:func:`softtripod.hardware.config.load_robot_config`).
    stop_event : threading.Event or None
        Set it for a clean stop.
    status_stream : file-like or None
        Live status line (default stderr; None: silent).
    handle_signals : bool
        In the main thread, turn SIGINT and SIGTERM into a clean stop (servos to the safe pose)
        while the loop runs; the previous handlers are restored afterwards.
    log_path : str or None
        Overrides ``loop.log_path``.
    duration_s : float or None
        Overrides ``loop.duration_s``, s.
    live_feed : LiveFeed or None
        Receives one row per control cycle (the live view reads it; publishing never blocks).
    controller : softtripod.control.base.Controller or None
        Runs instead of the ``[controller]`` table's (``robot --excite``: an open-loop player).

    Returns
    -------
    LoopSummary

    Raises
    ------
    ConfigError
        A table of the file is invalid (the message names the key).
    DataFileError
        The log's directory cannot be created or written (checked before anything opens).
    SerialLinkError, HardwareTimeout
        The board or the motion capture does not answer (no log is written).
    """
    from ..control.factory import build_controller
    from ..simulation.servo import ServoConfig, ServoModel
    from .natnet import NatNetClient, NatNetClientConfig

    loop_cfg = config.loop
    changes = {}
    if log_path is not None:
        changes["log_path"] = log_path
    if duration_s is not None:
        changes["duration_s"] = duration_s
    if changes:
        try:
            loop_cfg = dataclasses.replace(loop_cfg, **changes)
        except ValueError as exc:
            raise ConfigError(f"invalid 'loop': {exc}") from exc
    check_link_budget(config.servo, loop_cfg.rate_hz)
    model = _load_model(config.model)
    if controller is None:
        controller = build_controller(dict(config.controller), model, loop_cfg.rate_hz,
                                      path="controller")
    servo_cfg = from_dict(ServoConfig, dict(config.servo_model), "servo_model")
    mocap_cfg = from_dict(NatNetClientConfig, dict(config.mocap), "mocap")
    replica = ServoReplica(ServoModel(servo_cfg.replica()), latency_s=loop_cfg.command_latency_s)
    stop_event = stop_event or threading.Event()
    if loop_cfg.log_path:
        check_log_path(loop_cfg.log_path)  # before anything moves; creates nothing
    client = NatNetClient(mocap_cfg)
    loop = RobotLoop(controller, ServoDriver(config.servo), client,
                     config.reference.build, loop_cfg, replica,
                     status_stream=status_stream, live_feed=live_feed)

    def _on_signal(signum, _frame):
        loop.stop_cause = "signal"
        stop_event.set()

    previous = {}
    if handle_signals and threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, _on_signal)
    try:
        # The capture first (it moves nothing), then the loop opens the board, waits for the
        # first frame, and only then creates the log.
        with client:
            return loop.run(stop_event)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
