"""Performance metrics of a run, as pure functions of sampled signals.

Errors are the distance (mm) between the true P and the reference position; a vector error of shape
(N, k) is reduced to its Euclidean norm per sample. Times in s. A metric that cannot be reached
(never settled) is ``math.inf``; :func:`to_json_value` turns non-finite values into JSON null.
"""

from __future__ import annotations

import math

import numpy as np

from .._validation import as_array, check_nonnegative, check_positive
from ..errors import ParameterError, ShapeError

__all__ = ["error_norm", "settling_time", "overshoot", "iae", "rms_error", "max_error",
           "recovery_time", "steady_state_error", "saturated_fraction", "frame_commands",
           "limited_fractions", "high_frequency_rms", "limit_cycle", "to_json_value"]


def _signals(t, err, owner: str) -> tuple[np.ndarray, np.ndarray]:
    t = as_array(t, "t", owner, (None,))
    err = error_norm(err, owner)
    if err.shape != t.shape:
        raise ShapeError(f"The 'err' parameter of {owner} must have one sample per time; "
                         f"got {err.shape[0]} samples for {t.size} times")
    if t.size and np.any(np.diff(t) < 0):
        raise ParameterError(f"The 't' parameter of {owner} must be non-decreasing")
    return t, err


def error_norm(err, owner: str = "error_norm") -> np.ndarray:
    """Per-sample error magnitude, mm: ``err`` (N,) as |err|, (N, k) as its row norm.

    Parameters
    ----------
    err : array_like, shape (N,) or (N, k)
        Error samples, mm.
    owner : str
        Name used in error messages.
    """
    err = np.asarray(err, float)
    if err.ndim == 1:
        return np.abs(err)
    if err.ndim == 2:
        return np.sqrt(np.sum(err ** 2, axis=1))
    raise ShapeError(f"The 'err' parameter of {owner} must have shape (N,) or (N, k); got {err.shape}")


def _window(t, start_s, end_s):
    return (t >= start_s) & (t <= end_s)


def settling_time(t, err, band_mm: float, start_s: float = 0.0, interpolate: bool = True,
                  min_dwell_s: float = 0.0) -> float:
    """Time from ``start_s`` until the error enters ``band_mm`` for good, s.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, s (non-decreasing).
    err : array_like, shape (N,) or (N, k)
        Error, mm.
    band_mm : float
        Half-width of the band, mm (> 0); the error is inside when its norm is <= band_mm.
    start_s : float
        Time of the step (or disturbance release) from which the settling time is counted, s.
    interpolate : bool
        Locate the last entry into the band by linear interpolation between samples (otherwise
        the first in-band sample's time).
    min_dwell_s : float
        The error must stay in the band for at least this long after the entry, up to the end of
        the record (>= 0): an entry closer than ``min_dwell_s`` to the record's end is not
        settling but censoring (``inf``). A record shorter than bound + dwell can then never
        show a settling time within the bound.

    Returns
    -------
    float
        0 if the error never leaves the band after ``start_s``; ``inf`` if the last sample is
        outside the band, the dwell after the entry is too short, or there is no sample after
        ``start_s`` (a right-censored time: only "longer than the record allows" is known).
    """
    owner = "settling_time"
    t, e = _signals(t, err, owner)
    band = check_positive(band_mm, "band_mm", owner)
    dwell = check_nonnegative(min_dwell_s, "min_dwell_s", owner)
    sel = t >= start_s
    t, e = t[sel], e[sel]
    if t.size == 0 or e[-1] > band:
        return math.inf
    outside = np.flatnonzero(e > band)
    if outside.size == 0:
        return 0.0 if t[-1] - t[0] >= dwell else math.inf
    i = outside[-1]
    t_in = t[i + 1]
    if interpolate and e[i] != e[i + 1]:
        frac = (e[i] - band) / (e[i] - e[i + 1])
        t_in = t[i] + frac * (t[i + 1] - t[i])
    if t[-1] - t_in < dwell:
        return math.inf
    return float(t_in - start_s)


def overshoot(P, target, initial) -> float:
    """Largest excursion beyond the target along the step direction, mm (>= 0).

    Parameters
    ----------
    P : array_like, shape (N, 3)
        True positions after the step, mm.
    target : array_like, shape (3,)
        The new set-point, mm.
    initial : array_like, shape (3,)
        The position (or set-point) before the step, mm; must differ from ``target``.
    """
    owner = "overshoot"
    P = as_array(P, "P", owner, (None, 3))
    target = as_array(target, "target", owner, (3,))
    direction = target - as_array(initial, "initial", owner, (3,))
    size = float(np.linalg.norm(direction))
    if size == 0.0:
        raise ParameterError(f"The 'initial' parameter of {owner} must differ from 'target'")
    if P.shape[0] == 0:
        return 0.0
    beyond = (P - target) @ (direction / size)
    return float(max(0.0, beyond.max()))


def iae(t, err, start_s: float = 0.0, end_s: float = math.inf) -> float:
    """Integral of the absolute error over [start_s, end_s] (trapezoid rule), mm s.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, s.
    err : array_like, shape (N,) or (N, k)
        Error, mm.
    start_s, end_s : float
        Integration window, s.
    """
    t, e = _signals(t, err, "iae")
    sel = _window(t, start_s, end_s)
    t, e = t[sel], e[sel]
    if t.size < 2:
        return 0.0
    return float(np.sum(0.5 * (e[1:] + e[:-1]) * np.diff(t)))


def rms_error(t, err, start_s: float = 0.0, end_s: float = math.inf) -> float:
    """Root mean square of the error over the samples in [start_s, end_s], mm.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, s.
    err : array_like, shape (N,) or (N, k)
        Error, mm.
    start_s, end_s : float
        Window, s (NaN if it holds no sample).
    """
    t, e = _signals(t, err, "rms_error")
    e = e[_window(t, start_s, end_s)]
    return float(np.sqrt(np.mean(e ** 2))) if e.size else math.nan


def max_error(t, err, start_s: float = 0.0, end_s: float = math.inf) -> float:
    """Peak error over [start_s, end_s], mm (the peak after a disturbance when start_s is its onset).

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, s.
    err : array_like, shape (N,) or (N, k)
        Error, mm.
    start_s, end_s : float
        Window, s (NaN if it holds no sample).
    """
    t, e = _signals(t, err, "max_error")
    e = e[_window(t, start_s, end_s)]
    return float(e.max()) if e.size else math.nan


def recovery_time(t, err, release_time: float, band: float, min_dwell_s: float = 0.0) -> float:
    """Time after a disturbance's release until the error stays within ``band``, s.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, s.
    err : array_like, shape (N,) or (N, k)
        Error, mm.
    release_time : float
        When the disturbance ends, s.
    band : float
        Band half-width, mm (> 0).
    min_dwell_s : float
        Least time in the band after the return (:func:`settling_time`), s.

    Returns
    -------
    float
        :func:`settling_time` counted from ``release_time``: 0 if the error stays in the band,
        ``inf`` if it has not returned (and dwelt) by the end.
    """
    return settling_time(t, err, band, start_s=release_time, min_dwell_s=min_dwell_s)


def steady_state_error(t, err, window_s: float = 0.5) -> float:
    """Mean error over the last ``window_s`` seconds of the record, mm.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, s.
    err : array_like, shape (N,) or (N, k)
        Error, mm.
    window_s : float
        Length of the final window, s (>= 0; 0 = the last sample only).
    """
    t, e = _signals(t, err, "steady_state_error")
    window_s = check_nonnegative(window_s, "window_s", "steady_state_error")
    if t.size == 0:
        return math.nan
    return float(np.mean(e[t >= t[-1] - window_s]))


def saturated_fraction(u, u_min, u_max, tol: float = 1e-9) -> float:
    """Fraction of samples in which at least one command is at or beyond a range limit.

    Parameters
    ----------
    u : array_like, shape (N, 3)
        Commands, rad (the controller's unrounded output).
    u_min, u_max : float or array_like, shape (3,)
        Range limits, rad.
    tol : float
        A command within ``tol`` rad of a limit counts as saturated.
    """
    u = as_array(u, "u", "saturated_fraction", (None, None))
    if u.shape[0] == 0:
        return math.nan
    hit = (u <= np.asarray(u_min, float) + tol) | (u >= np.asarray(u_max, float) - tol)
    return float(np.mean(np.any(hit, axis=1)))


def frame_commands(t_capture, u) -> tuple[np.ndarray, np.ndarray]:
    """The commands of the control frames: one row per distinct capture time.

    A run's log holds the command on every grid step (several per frame); rates and spectra of
    the command are properties of the frames.

    Parameters
    ----------
    t_capture : array_like, shape (N,)
        Capture time of the measurement each logged command answered, s (non-decreasing).
    u : array_like, shape (N, 3)
        Commands, rad.

    Returns
    -------
    (ndarray (M,), ndarray (M, 3))
        Frame times (s) and the command of each frame (rad).
    """
    owner = "frame_commands"
    t_capture = as_array(t_capture, "t_capture", owner, (None,))
    u = as_array(u, "u", owner, (t_capture.size, None))
    if t_capture.size == 0:
        return t_capture, u
    first = np.concatenate([[True], np.diff(t_capture) > 0])
    return t_capture[first], u[first]


def limited_fractions(t_frames, u_frames, u_min, u_max, rate_max, start_s: float = -math.inf,
                      tol_rad: float = 1e-9) -> dict:
    """Share of control frames with a command at a range limit, at the rate limit, or either.

    A command that moves by ``rate_max`` times the frame interval is as saturated as one pinned at
    a range limit: a loop cycling at the rate limit (a slew-rate limit cycle) never touches the
    range and is invisible to :func:`saturated_fraction`.

    Parameters
    ----------
    t_frames : array_like, shape (M,)
        Frame times, s (:func:`frame_commands`).
    u_frames : array_like, shape (M, 3)
        The frames' commands, rad.
    u_min, u_max : float or array_like (3,)
        Range limits, rad.
    rate_max : float or array_like (3,)
        Rate limit, rad/s (None or inf: no rate limit).
    start_s : float
        Only frames at or after this time count, s.
    tol_rad : float
        A command within ``tol_rad`` of a range limit, or a move within 1e-6 relative (and
        ``tol_rad``) of the rate limit, counts.

    Returns
    -------
    dict
        ``range``, ``rate`` and ``any`` (fractions in [0, 1]; NaN without frames).
    """
    owner = "limited_fractions"
    t = as_array(t_frames, "t_frames", owner, (None,))
    u = as_array(u_frames, "u_frames", owner, (t.size, None))
    keep = t >= start_s
    if np.count_nonzero(keep) < 2:
        return {"range": math.nan, "rate": math.nan, "any": math.nan}
    at_range = (u <= np.asarray(u_min, float) + tol_rad) | (u >= np.asarray(u_max, float) - tol_rad)
    at_rate = np.zeros_like(at_range)
    if rate_max is not None:
        step = np.asarray(rate_max, float) * np.diff(t)[:, None]
        moved = np.abs(np.diff(u, axis=0))
        at_rate[1:] = np.isfinite(step) & (moved >= step * (1.0 - 1e-6) - tol_rad) & (step > 0)
    rng, rate = np.any(at_range, axis=1)[keep], np.any(at_rate, axis=1)[keep]
    return {"range": float(np.mean(rng)), "rate": float(np.mean(rate)),
            "any": float(np.mean(rng | rate))}


def high_frequency_rms(t_frames, u_frames, cutoff_hz: float, start_s: float = -math.inf) -> float:
    """RMS of the command's part above ``cutoff_hz`` (rad), largest over the axes.

    The frames after ``start_s`` (uniformly spaced) go through a zero-phase 4th-order
    Butterworth high-pass at the cutoff (``scipy.signal.sosfiltfilt``, odd extension at the ends,
    so a ramp or a held step leaves nothing), and the RMS of what passes is taken per axis. With
    the cutoff a few times above the closed loop's bandwidth, this is the command's chatter:
    unlike a rate, it does not saturate at the servo's rate limit (a rate-limited cycle of twice
    the amplitude has twice the RMS), and a slow, clean step has almost none.

    Parameters
    ----------
    t_frames : array_like, shape (M,)
        Frame times, s (uniform spacing assumed; the mean interval is used).
    u_frames : array_like, shape (M, 3)
        Commands, rad.
    cutoff_hz : float
        Lower edge of the counted band, Hz (> 0, below the Nyquist frequency).
    start_s : float
        First time counted, s.

    Returns
    -------
    float
        rad (0 for fewer than 16 frames).
    """
    from scipy import signal

    owner = "high_frequency_rms"
    cutoff = check_positive(cutoff_hz, "cutoff_hz", owner)
    t = as_array(t_frames, "t_frames", owner, (None,))
    u = as_array(u_frames, "u_frames", owner, (t.size, None))
    keep = t >= start_s
    t, u = t[keep], u[keep]
    if t.size < 16:
        return 0.0
    nyquist = 0.5 / float(np.mean(np.diff(t)))
    if cutoff >= nyquist:
        raise ParameterError(f"The 'cutoff_hz' parameter of {owner} must be below the frames' "
                             f"Nyquist frequency {nyquist:.3g} Hz; got {cutoff!r}")
    sos = signal.butter(4, cutoff / nyquist, btype="highpass", output="sos")
    high = signal.sosfiltfilt(sos, u, axis=0, padtype="odd", padlen=min(t.size - 1, 3 * 15))
    return float(np.sqrt(np.mean(high ** 2, axis=0)).max())


def limit_cycle(t_frames, u_frames, rate_max, cutoff_hz: float, window_s: float = 0.5,
                rate_share: float = 0.5, rms_rad: float = math.radians(1.0)) -> bool:
    """Whether the command is in a sustained limit cycle at the end of the record.

    Over the last ``window_s`` seconds: at least ``rate_share`` of the frames move at the rate
    limit, or the command's RMS above ``cutoff_hz`` (:func:`high_frequency_rms`) exceeds
    ``rms_rad``. A loop that has settled holds its command (noise moves it by a fraction of a
    degree); one that still oscillates at the end of the record will not stop by itself.

    Parameters
    ----------
    t_frames, u_frames : array_like
        Frames, s and rad (:func:`frame_commands`).
    rate_max : float or array_like (3,)
        Rate limit, rad/s.
    cutoff_hz : float
        As in :func:`high_frequency_rms`, Hz.
    window_s : float
        Final window, s.
    rate_share : float
        Share of rate-limited frames that flags a cycle, in (0, 1].
    rms_rad : float
        High-frequency RMS that flags a cycle, rad (default one degree).
    """
    t = as_array(t_frames, "t_frames", "limit_cycle", (None,))
    if t.size < 4:
        return False
    start = t[-1] - check_positive(window_s, "window_s", "limit_cycle")
    rate = limited_fractions(t, u_frames, -math.inf, math.inf, rate_max, start_s=start)["rate"]
    hf = high_frequency_rms(t, u_frames, cutoff_hz, start_s=start)
    return bool(rate >= rate_share or hf > rms_rad)


def to_json_value(value):
    """A metric as a JSON-safe value: non-finite floats and None become None."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None
