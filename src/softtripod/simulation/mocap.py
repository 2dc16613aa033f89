"""A motion-capture model (OptiTrack-like): frame rate, latency, marker noise, dropped frames.

Three markers are glued on the top piece (paper Section VII-A); the system reports each marker with
independent Gaussian noise of standard deviation ``noise_mm`` per coordinate, and P is their
centroid minus the centroid of the rigid-body definition ``marker_offsets_mm`` (zero for the
default triangle), so the noise of P is ``noise_mm / sqrt(3)`` per coordinate. A frame captured at
``t`` becomes available at ``t + latency_s``; each frame is lost with probability
``drop_probability``, independently.

Randomness: two streams spawned from ``seed`` (drops, noise), one draw of each per frame, whether or
not the frame is dropped, so that :meth:`MotionCapture.draw` (batch) and :meth:`MotionCapture.capture`
(streaming) give the same numbers frame for frame.
"""

from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from .._validation import as_array, check_nonnegative
from ..errors import NotResetError, ParameterError, ParameterTypeError

__all__ = ["MotionCaptureConfig", "MotionCapture", "MocapSample", "DEFAULT_MARKER_OFFSETS_MM"]

#: Three markers on a circle of radius 10 mm in the x-z plane, at the motors' azimuths (mm).
DEFAULT_MARKER_OFFSETS_MM = tuple(
    (round(10.0 * math.cos(a), 12), 0.0, round(10.0 * math.sin(a), 12))
    for a in (0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0))


@numba.njit(cache=True)
def measure(markers, unit_noise, noise_mm, centre, measured, position):
    """One frame: ``measured`` = true markers (mm, (3, 3)) + noise_mm x unit noise (3, 3), and
    ``position`` (3,) = their centroid minus the rigid body's centre ``centre`` (mm)."""
    for i in range(3):
        acc = 0.0
        for j in range(3):
            m = markers[j, i] + noise_mm * unit_noise[j, i]
            measured[j, i] = m
            acc += m
        position[i] = acc / 3.0 - centre[i]


@dataclasses.dataclass(frozen=True)
class MotionCaptureConfig:
    """Motion-capture parameters.

    Parameters
    ----------
    rate_hz : float
        Frame rate, Hz (> 0); default 120.
    latency_s : float
        Delay from capture to availability, s (>= 0); default 0.005 (NOTES.md: about 5.6 ms).
    noise_mm : float
        Standard deviation of each marker coordinate, mm (>= 0); default 0.2.
    drop_probability : float
        Probability that a frame is lost, in [0, 1); default 0.
    marker_offsets_mm : tuple of 3 (x, y, z) tuples
        Rigid-body definition: marker positions relative to P, mm, shape (3, 3).
    seed : int
        Seed of the noise and drop streams (>= 0).
    """

    rate_hz: float = 120.0
    latency_s: float = 0.005
    noise_mm: float = 0.2
    drop_probability: float = 0.0
    marker_offsets_mm: tuple[tuple[float, float, float], tuple[float, float, float],
                             tuple[float, float, float]] = DEFAULT_MARKER_OFFSETS_MM
    seed: int = 0

    def __post_init__(self):
        owner = "MotionCaptureConfig"
        rate = float(self.rate_hz)
        if not (math.isfinite(rate) and rate > 0):
            raise ParameterError(f"The 'rate_hz' parameter of {owner} must be > 0; got {self.rate_hz!r}")
        object.__setattr__(self, "rate_hz", rate)
        object.__setattr__(self, "latency_s", check_nonnegative(self.latency_s, "latency_s", owner))
        object.__setattr__(self, "noise_mm", check_nonnegative(self.noise_mm, "noise_mm", owner))
        p = float(self.drop_probability)
        if not (0.0 <= p < 1.0):
            raise ParameterError(f"The 'drop_probability' parameter of {owner} must be in [0, 1); "
                             f"got {self.drop_probability!r}")
        object.__setattr__(self, "drop_probability", p)
        offsets = as_array(self.marker_offsets_mm, "marker_offsets_mm", owner, (3, 3))
        object.__setattr__(self, "marker_offsets_mm", tuple(tuple(float(v) for v in row)
                                                            for row in offsets))
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ParameterError(f"The 'seed' parameter of {owner} must be an integer >= 0; got {self.seed!r}")

    @property
    def period_s(self) -> float:
        """Frame period, s."""
        return 1.0 / self.rate_hz


@dataclasses.dataclass(frozen=True)
class MocapSample:
    """One motion-capture frame.

    Parameters
    ----------
    frame : int
        Frame number (0 at reset).
    t_capture_s : float
        When the markers were seen, s.
    t_available_s : float
        When the frame reaches the controller, s (capture + latency).
    position_mm : ndarray, shape (3,)
        Measured P, mm (NaN when dropped).
    markers_mm : ndarray, shape (3, 3)
        Measured markers, mm (NaN when dropped).
    dropped : bool
        Whether the frame was lost.
    """

    frame: int
    t_capture_s: float
    t_available_s: float
    position_mm: np.ndarray
    markers_mm: np.ndarray
    dropped: bool


class MotionCapture:
    """Streaming motion capture: ``reset()``, then ``capture(markers, t)`` once per frame.

    Parameters
    ----------
    config : MotionCaptureConfig
        Rate, latency, noise, drops, rigid body and seed.
    """

    def __init__(self, config: MotionCaptureConfig | None = None):
        self.config = config

    def reset(self) -> None:
        """Restart the frame counter and both random streams from the seed."""
        if self.config is None:
            self.config = MotionCaptureConfig()
        if not isinstance(self.config, MotionCaptureConfig):
            raise ParameterTypeError(f"The 'config' parameter of MotionCapture must be a "
                            f"MotionCaptureConfig; got {type(self.config).__name__}")
        drop_seq, noise_seq = np.random.SeedSequence(self.config.seed).spawn(2)
        self._drop_rng = np.random.default_rng(drop_seq)
        self._noise_rng = np.random.default_rng(noise_seq)
        self._offsets = np.asarray(self.config.marker_offsets_mm, float)
        self._centre = self._offsets.mean(axis=0)
        self._frame = 0

    @property
    def centre_mm(self) -> np.ndarray:
        """Centroid of the rigid-body definition ``marker_offsets_mm``, mm (3,) (after reset)."""
        if not hasattr(self, "_centre"):
            raise NotResetError("MotionCapture.centre_mm read before reset()")
        return self._centre.copy()

    def frame_time(self, frame: int) -> float:
        """Nominal capture time of frame number ``frame``, s."""
        return frame * self.config.period_s

    @property
    def frame(self) -> int:
        """Number of frames captured since reset."""
        if not hasattr(self, "_frame"):
            raise NotResetError("MotionCapture.capture() called before reset()")
        return self._frame

    def capture(self, markers_mm, t_capture_s: float) -> MocapSample:
        """Measure the true markers (mm, (3, 3)) seen at ``t_capture_s`` (s): one frame.

        Returns a :class:`MocapSample`; a dropped frame has NaN positions and ``dropped=True``.
        """
        frame = self.frame
        markers = as_array(markers_mm, "markers_mm", "MotionCapture.capture", (3, 3))
        drop = self._drop_rng.random() < self.config.drop_probability
        noise = self._noise_rng.standard_normal((3, 3))
        self._frame = frame + 1
        t = float(t_capture_s)
        t_av = t + self.config.latency_s
        if drop:
            nan = np.full(3, np.nan)
            return MocapSample(frame, t, t_av, nan, np.full((3, 3), np.nan), True)
        measured = np.empty((3, 3))
        position = np.empty(3)
        measure(np.ascontiguousarray(markers), noise, self.config.noise_mm, self._centre, measured,
                position)
        return MocapSample(frame, t, t_av, position, measured, False)

    def draw(self, n_frames: int) -> tuple[np.ndarray, np.ndarray]:
        """Batch draws for the next ``n_frames`` frames: (dropped (N,) bool, P noise (N, 3) mm).

        The P noise is the centroid of the marker noise, as :meth:`capture` computes it; the
        frame counter advances by ``n_frames``.
        """
        dropped, markers = self.draw_markers(n_frames)
        centroid = (markers[:, 0] + markers[:, 1] + markers[:, 2]) / 3.0
        return dropped, self.config.noise_mm * centroid

    def draw_markers(self, n_frames: int, out: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Batch draws for the next ``n_frames`` frames: (dropped (N,) bool, unit marker noise
        (N, 3, 3), standard deviation 1, to be scaled by ``noise_mm``).

        The numbers of :meth:`capture` frame for frame; the frame counter advances by
        ``n_frames``. Without drops (``drop_probability`` 0) the drop stream is advanced past its
        ``n_frames`` uniforms (one 64-bit output each) instead of drawing them, since none can fall
        below 0.

        Parameters
        ----------
        n_frames : int
            Number of frames (>= 0).
        out : ndarray, shape (n_frames, 3, 3), optional
            C-contiguous float64 array to fill with the marker noise (returned as the second item).
        """
        frame = self.frame
        n = int(n_frames)
        if n < 0:
            raise ParameterError(f"The 'n_frames' parameter of MotionCapture.draw must be >= 0; got {n_frames!r}")
        if self.config.drop_probability > 0.0:
            dropped = self._drop_rng.random(n) < self.config.drop_probability
        else:
            self._drop_rng.bit_generator.advance(n)
            dropped = np.zeros(n, bool)
        if out is None:
            markers = self._noise_rng.standard_normal((n, 3, 3))
        else:
            if not (isinstance(out, np.ndarray) and out.shape == (n, 3, 3) and out.dtype == np.float64
                    and out.flags.c_contiguous):
                raise ParameterError(f"The 'out' parameter of MotionCapture.draw_markers must be a "
                                 f"C-contiguous float64 array of shape {(n, 3, 3)}; got "
                                 f"{getattr(out, 'shape', type(out).__name__)}")
            markers = self._noise_rng.standard_normal(out=out)
        self._frame = frame + n
        return dropped, markers
