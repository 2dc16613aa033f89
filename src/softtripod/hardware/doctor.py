"""Bring-up checks of a kit: servo board, motion capture, and each servo's effect on P.

:func:`run_doctor` (``softtripod doctor``) checks, in this order and in a few seconds:

1. **serial**: the configured endpoint, or the USB serial ports whose identity is a known servo
   board (:mod:`softtripod.hardware.usb_ids`, pyserial's listing on Linux, macOS and Windows);
2. **natnet**: the server answers, its version, its model definitions hold the configured marker
   set (with its marker count), frames arrive (rate) and P at rest lies where the kit's P lies;
3. **servos**: from the rest pose each servo in turn moves ``probe_deg`` up and back; the
   displacement of P per radian (a column of the measured static gain, mm/rad) is compared with
   the kit's: :data:`KIT_GAIN_MM_PER_RAD`, the static gain of the synthetic model (servo i raises
   P and pulls it away from leg i; the FEM tripod's has the same pattern, 1.3 to 1.7 times
   larger). The best assignment of measured to expected columns, over the 6 permutations and
   the signs, tells swapped plugs and reversed servos; a column far too small or too large
   tells a dead servo or a wrong gain.

Every finding is one line, ``ok`` or ``FIX`` with what to do. The servos end at the safe pose.
Units: mm, rad (degrees only in the servo options and messages).
"""

from __future__ import annotations

import dataclasses
import itertools
import time

import numpy as np

__all__ = ["DoctorReport", "Finding", "KIT_GAIN_MM_PER_RAD", "KIT_REST_MM", "diagnose_gain",
           "run_doctor"]

#: The kit's static gain dP/du at the rest pose, mm/rad, column i for servo i: that of
#: :func:`softtripod.simulation.nominal_plant.synthetic_model` (-A_p^-1 B).
KIT_GAIN_MM_PER_RAD = np.array([[-8.0, 4.0, 4.0],
                                [5.0, 5.0, 5.0],
                                [0.0, -6.93, 6.93]])
#: Where P lies at the rest pose in the robot frame, mm (FEM tripod: 33.1 above the base).
KIT_REST_MM = np.array([0.0, 33.0, 0.0])
#: A measured column is trusted when its direction matches the expected one this well (cosine).
_MATCH_COSINE = 0.8
#: Rough gain: a column between these multiples of the expected one's length is fine.
_GAIN_RANGE = (0.33, 3.0)


@dataclasses.dataclass
class Finding:
    """One line of the report: ``ok`` (True) or a fix to make.

    Attributes
    ----------
    topic : str
        What was checked ("serial", "natnet", "servo 2", ...).
    ok : bool
        True when nothing needs fixing.
    text : str
        What was found, or what to fix, in one line.
    """

    topic: str
    ok: bool
    text: str

    def line(self) -> str:
        """``ok   topic: text`` or ``FIX  topic: text``."""
        return f"{'ok ' if self.ok else 'FIX'}  {self.topic}: {self.text}"


@dataclasses.dataclass
class DoctorReport:
    """All findings of a doctor run.

    Attributes
    ----------
    findings : list of Finding
        In the order they were checked.
    gain_mm_per_rad : list or None
        Measured (3, 3) gain dP/du of the probe moves, mm/rad (None when no servo was moved).
    rest_mm : list or None
        P at rest before the probe moves, mm.
    wiring : list or None
        The wiring that explains the measured gain best ("2,1,-3" form, as ints), or None.
    duration_s : float
        Time taken, s.
    """

    findings: list = dataclasses.field(default_factory=list)
    gain_mm_per_rad: list | None = None
    rest_mm: list | None = None
    wiring: list | None = None
    duration_s: float = 0.0

    @property
    def ok(self) -> bool:
        """True when nothing needs fixing."""
        return all(f.ok for f in self.findings)

    def add(self, topic: str, ok: bool, text: str) -> None:
        self.findings.append(Finding(topic, ok, text))

    def to_dict(self) -> dict:
        return {"ok": self.ok, "findings": [dataclasses.asdict(f) for f in self.findings],
                "gain_mm_per_rad": self.gain_mm_per_rad, "rest_mm": self.rest_mm,
                "wiring": self.wiring, "duration_s": self.duration_s}


def diagnose_gain(measured, expected=KIT_GAIN_MM_PER_RAD, noise_mm_per_rad: float = 0.5):
    """Which arm each servo channel moves, in which direction, and how strongly.

    Parameters
    ----------
    measured : array_like, shape (3, 3)
        Measured dP/du, mm/rad, column i for board channel i.
    expected : array_like, shape (3, 3)
        The kit's, mm/rad, column k for arm k.
    noise_mm_per_rad : float
        Columns shorter than this count as "P does not move", mm/rad.

    Returns
    -------
    (wiring, lines)
        ``wiring``: three signed ints (channel i drives arm |w_i|, reversed when < 0, as
        :func:`softtripod.hardware.kit.parse_wiring`), or None when a column matches no arm;
        ``lines``: list of (ok, text), one per finding.
    """
    M = np.asarray(measured, dtype=float)
    G = np.asarray(expected, dtype=float)
    norms = np.linalg.norm(M, axis=0)
    lines = []
    dead = [i for i in range(3) if norms[i] < noise_mm_per_rad]
    for i in dead:
        lines.append((False, f"servo {i + 1} does not move P ({norms[i]:.2f} mm/rad): check its "
                             "plug, its power and that its horn is fixed to the arm"))
    if dead:
        return None, lines
    cos = (M / norms).T @ (G / np.linalg.norm(G, axis=0))   # cos[i, k]: channel i vs arm k
    best, best_score = None, -np.inf
    for perm in itertools.permutations(range(3)):
        score = sum(abs(cos[i, perm[i]]) for i in range(3))
        if score > best_score:
            best, best_score = perm, score
    wiring = [int(np.sign(cos[i, best[i]]) or 1) * (best[i] + 1) for i in range(3)]
    unmatched = [i for i in range(3) if abs(cos[i, best[i]]) < _MATCH_COSINE]
    for i in unmatched:
        lines.append((False, f"servo {i + 1} moves P along ({', '.join(f'{v:.2f}' for v in M[:, i] / norms[i])}), "
                             f"like no arm of the kit (best cosine {abs(cos[i, best[i]]):.2f}): "
                             "check the capture frame ([mocap.transform], robot --calibrate) "
                             "and the arm's mounting"))
    if unmatched:
        return None, lines
    swapped = [i for i in range(3) if best[i] != i]
    if swapped:
        for cycle in _cycles(best):
            if len(cycle) == 2:
                a, b = cycle
                lines.append((False, f"servos {a + 1} and {b + 1} are swapped: swap their plugs on "
                                     f"the board (or swap their [servo] slots/channels)"))
            else:
                text = ", ".join(f"channel {i + 1} drives arm {best[i] + 1}" for i in cycle)
                lines.append((False, f"servo plugs in a cycle ({text}): plug each servo into "
                                     "its arm's channel"))
    for i in range(3):
        if wiring[i] < 0:
            lines.append((False, f"servo {i + 1} turns its arm the wrong way (P moves opposite "
                                 f"to the model): set [servo] sign = {_sign_hint(i)} or remount "
                                 "its horn"))
    for i in range(3):
        k = best[i]
        ratio = norms[i] / np.linalg.norm(G[:, k])
        if not _GAIN_RANGE[0] <= ratio <= _GAIN_RANGE[1]:
            lines.append((False, f"servo {i + 1}: P moves {ratio:.2f} times what the model says "
                                 f"({norms[i]:.1f} mm/rad): check the capture scale "
                                 "([mocap.transform] scale) and the horn's arm length"))
    if not any(not ok for ok, _ in lines):
        ratios = [norms[i] / np.linalg.norm(G[:, best[i]]) for i in range(3)]
        lines.append((True, "each servo moves its own arm the right way; gain "
                            + ", ".join(f"{r:.2f}" for r in ratios) + " x the model's"))
    return wiring, lines


def _sign_hint(i: int) -> str:
    sign = [1, 1, 1]
    sign[i] = -1
    return "[" + ", ".join(str(s) for s in sign) + "]"


def _cycles(perm) -> list[list[int]]:
    seen, out = set(), []
    for start in range(len(perm)):
        if start in seen or perm[start] == start:
            continue
        cycle, i = [], start
        while i not in seen:
            seen.add(i)
            cycle.append(i)
            i = perm[i]
        out.append(cycle)
    return out


def _mean_P(client, duration_s: float, min_frames: int = 3) -> tuple[np.ndarray | None, int]:
    """Average P over ``duration_s`` of frames (mm), and the number of frames."""
    end = time.monotonic() + duration_s
    values = []
    while time.monotonic() < end:
        frame = client.read_frame(max(0.0, end - time.monotonic()))
        if frame is not None and frame.P_mm is not None:
            values.append(np.asarray(frame.P_mm, dtype=float))
    if len(values) < min_frames:
        return None, len(values)
    return np.mean(values, axis=0), len(values)


def _check_serial(report: DoctorReport, servo, lister) -> str:
    """The endpoint to use: the configured one, else the best known board among the ports."""
    from .usb_ids import find_servo_ports, list_serial_ports

    if servo.endpoint:
        report.add("serial", True, f"using {servo.endpoint} ({servo.protocol} protocol)")
        return servo.endpoint
    try:
        ports = list_serial_ports(lister)
    except Exception as exc:  # noqa: BLE001 - a broken listing must not hide the other checks
        report.add("serial", False, f"cannot list serial ports ({exc}); give --serial PORT")
        return ""
    boards = find_servo_ports(lambda: [_Raw(p) for p in ports])
    if not boards:
        others = ", ".join(f"{p.device} ({p.usb_id})" for p in ports) or "none"
        report.add("serial", False, f"no known servo board among the serial ports ({others}): "
                                    "plug the board in (check the cable carries data), install "
                                    "its USB driver (CH340 on macOS/Windows), or give --serial")
        return ""
    first = boards[0]
    more = f"; also {', '.join(b.device for b in boards[1:])}" if len(boards) > 1 else ""
    report.add("serial", True, f"found {first.board.name} ({first.usb_id}) at {first.device}"
                               f"{more}; set [servo] endpoint = \"{first.device}\"")
    return first.device


class _Raw:
    """A listed port re-wrapped for :func:`find_servo_ports` (one listing, not two)."""

    def __init__(self, info):
        self.device, self.vid, self.pid = info.device, info.vid, info.pid
        self.description, self.serial_number = info.description, info.serial_number


def _check_natnet(report: DoctorReport, client, mocap) -> bool:
    from .natnet import MarkerSetDescription

    try:
        client.connect()
    except Exception as exc:  # noqa: BLE001 - every failure becomes a line
        report.add("natnet", False, f"no NatNet server at {mocap.server_address}:"
                                    f"{mocap.command_port} ({exc}): start Motive's streaming "
                                    "(Local Interface, unicast/multicast as [mocap]) or fix "
                                    "[mocap] server_address/command_port")
        return False
    info = client.server_info
    sets = [d for d in client.model_definitions if isinstance(d, MarkerSetDescription)]
    names = ", ".join(f"{d.name} ({len(d.marker_names)} markers)" for d in sets) or "none"
    report.add("natnet", True, f"{getattr(info, 'application_name', 'server')} NatNet "
                               f"{'.'.join(str(v) for v in client.version)} at "
                               f"{mocap.server_address}:{mocap.command_port}; marker sets: {names}")
    if mocap.source == "marker_set":
        match = [d for d in sets if d.name == mocap.marker_set]
        if match and len(match[0].marker_names) != mocap.marker_count:
            report.add("markers", False, f"marker set {mocap.marker_set!r} has "
                                         f"{len(match[0].marker_names)} markers, [mocap] "
                                         f"marker_count = {mocap.marker_count}: fix one")
            return False
    return True


def run_doctor(config, probe_deg: float = 6.0, settle_s: float = 0.35, average_s: float = 0.15,
               move: bool = True, lister=None, expected=KIT_GAIN_MM_PER_RAD) -> DoctorReport:
    """Check the board, the capture and the servos' effect on P (see the module docstring).

    Parameters
    ----------
    config : RobotConfig
        The robot file ([servo], [mocap]).
    probe_deg : float
        How far each servo moves up from the rest pose, degrees (clamped to the limits).
    settle_s : float
        Wait after each move before averaging, s.
    average_s : float
        Frames averaged per pose, s.
    move : bool
        False: only the serial and capture checks (nothing moves).
    lister : callable or None
        Serial port lister (default pyserial's).
    expected : array_like (3, 3)
        The kit's dP/du, mm/rad.

    Returns
    -------
    DoctorReport
    """
    from ..config import from_dict
    from .natnet import NatNetClient, NatNetClientConfig
    from .servo_driver import ServoDriver

    start = time.monotonic()
    report = DoctorReport()
    endpoint = _check_serial(report, config.servo, lister)
    try:
        mocap = from_dict(NatNetClientConfig, dict(config.mocap), "mocap")
    except Exception as exc:  # noqa: BLE001
        report.add("natnet", False, f"invalid [mocap] table: {exc}")
        report.duration_s = time.monotonic() - start
        return report
    client = NatNetClient(mocap)
    try:
        if not _check_natnet(report, client, mocap):
            return report
        rest, frames = _mean_P(client, 0.3)
        if rest is None:
            report.add("frames", False, f"{frames} frames with P in 0.3 s: check that the "
                                        f"markers of {mocap.marker_set!r} are tracked and inside "
                                        "the workspace box of [mocap]")
            return report
        rate = frames / 0.3
        report.add("frames", True, f"{rate:.0f} frames/s, P = ({rest[0]:.1f}, {rest[1]:.1f}, "
                                   f"{rest[2]:.1f}) mm")
        report.rest_mm = rest.tolist()
        if not endpoint or not move:
            return report
        driver = ServoDriver(dataclasses.replace(config.servo, endpoint=endpoint))
        try:
            u0 = driver.open()
        except Exception as exc:  # noqa: BLE001
            report.add("serial", False, f"cannot open {endpoint} ({exc}): close other programs "
                                        "using it (Arduino IDE's monitor); on Linux join the "
                                        "'dialout' group")
            return report
        try:
            time.sleep(settle_s)
            base, _ = _mean_P(client, average_s)
            if base is None:
                report.add("frames", False, "frames stopped when the servos were powered")
                return report
            offset = base - KIT_REST_MM
            if np.linalg.norm(offset) > 10.0:
                report.add("frame", False, f"P at the rest pose is {np.linalg.norm(offset):.1f} mm "
                                           f"from where the kit's P rests ({KIT_REST_MM[1]:.0f} mm "
                                           "above the base centre): fit [mocap.transform] "
                                           "(softtripod robot --calibrate)")
            step = np.radians(probe_deg)
            columns = []
            for i in range(3):
                target = np.array(u0, dtype=float)
                target[i] += step
                reached = driver.move_to(target)
                time.sleep(settle_s)
                P, _ = _mean_P(client, average_s)
                driver.move_to(u0)
                if P is None:
                    report.add("frames", False, f"frames stopped while servo {i + 1} moved")
                    return report
                du = float(reached[i] - u0[i]) or step
                columns.append((P - base) / du)
                time.sleep(settle_s * 0.6)
            M = np.column_stack(columns)
            report.gain_mm_per_rad = M.tolist()
            wiring, lines = diagnose_gain(M, expected)
            report.wiring = wiring
            for ok, text in lines:
                report.add("servos", ok, text)
        finally:
            driver.close()
    finally:
        client.close()
        report.duration_s = time.monotonic() - start
    return report
