"""The transform from the motion-capture frame to the robot frame, and its calibration.

Motive streams positions in its own frame (metres by default, y up, origin and heading wherever the
ground plane was set). The controller needs P in the robot frame (mm, origin at the base centre,
y up, motor 1 on +x; :mod:`softtripod.model.frame`). A similarity transform maps one to the other:

.. math::

    p_{robot} = s \\, R \\, p_{capture} + t

with :math:`R` a rotation (3 x 3, det +1), :math:`s` the scale in mm per capture unit (1000 for
Motive's metres) and :math:`t` the translation in mm. :func:`fit_capture_transform` estimates
:math:`(R, t[, s])` from corresponding points by the closed-form least-squares solution of Umeyama
(1991); :func:`calibrate_transform` collects those points by commanding a few servo poses.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Callable, Protocol, Sequence

import numpy as np

from ..._validation import as_array, check_nonnegative, check_positive
from ...errors import HardwareTimeout, ParameterError, ShapeError, SingularMatrixError

__all__ = ["CaptureTransform", "CalibrationResult", "fit_capture_transform",
           "calibrate_transform"]

_IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
#: How far from orthonormal a configured rotation may be (rounding in a TOML file) before it is
#: rejected; within it, the matrix is replaced by the nearest rotation.
_ORTHONORMAL_TOLERANCE = 1e-4


def _nearest_rotation(matrix: np.ndarray) -> np.ndarray:
    """The rotation closest to ``matrix`` in the Frobenius norm (polar decomposition by SVD)."""
    u, _, vt = np.linalg.svd(matrix)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    return u @ np.diag([1.0, 1.0, d]) @ vt


@dataclasses.dataclass(frozen=True)
class CaptureTransform:
    """Similarity transform from the capture frame to the robot frame: ``p_mm = scale R p + t``.

    Parameters
    ----------
    rotation : 3 x 3 nested sequence of float
        Rotation matrix R (rows), dimensionless, orthonormal with determinant +1. A matrix within
        1e-4 of a rotation (rounded decimals in a config file) is replaced by the nearest rotation.
        The identity suits Motive's default y-up frame with its origin at the robot's base centre
        and its +x axis through motor 1.
    translation : sequence of 3 float
        Translation t, mm, in the robot frame: where the capture frame's origin lies.
    scale : float
        s, mm per capture unit: 1000.0 for Motive's metres, 1.0 if Motive streams millimetres.

    Notes
    -----
    Loaded from TOML with :func:`softtripod.config.from_dict`; ``rotation`` is a table of three
    rows, e.g. ``rotation = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]``.
    """

    rotation: tuple[tuple[float, float, float], tuple[float, float, float],
                    tuple[float, float, float]] = _IDENTITY
    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: float = 1000.0

    def __post_init__(self):
        owner = "CaptureTransform"
        rot = as_array(self.rotation, "rotation", owner, (3, 3))
        error = np.max(np.abs(rot.T @ rot - np.eye(3)))
        if error > _ORTHONORMAL_TOLERANCE or np.linalg.det(rot) <= 0.0:
            raise ParameterError(f"The 'rotation' parameter of {owner} must be a rotation matrix "
                                 f"(orthonormal, determinant +1); got {rot.tolist()!r} "
                                 f"(|R^T R - I| = {error:.3g}, det = {np.linalg.det(rot):.3g})")
        rot = _nearest_rotation(rot)
        trans = as_array(self.translation, "translation", owner, (3,))
        scale = check_positive(self.scale, "scale", owner)
        object.__setattr__(self, "rotation", tuple(tuple(float(v) for v in row) for row in rot))
        object.__setattr__(self, "translation", tuple(float(v) for v in trans))
        object.__setattr__(self, "scale", scale)
        # Cached arrays for the hot path (one frame = one call); not part of equality or repr.
        object.__setattr__(self, "_r", rot)
        object.__setattr__(self, "_t", trans.copy())

    @property
    def rotation_matrix(self) -> np.ndarray:
        """R as a (3, 3) array (a copy), dimensionless."""
        return self._r.copy()

    @property
    def translation_mm(self) -> np.ndarray:
        """t as a (3,) array (a copy), mm."""
        return self._t.copy()

    def to_robot(self, points) -> np.ndarray:
        """Map capture-frame points (capture units, shape (3,) or (k, 3)) to robot-frame mm."""
        pts = np.asarray(points, dtype=float)
        if pts.shape[-1:] != (3,) or pts.ndim > 2:
            raise ShapeError("The 'points' parameter of CaptureTransform.to_robot must have shape "
                             f"(3,) or (k, 3); got {pts.shape}")
        return self.scale * pts @ self._r.T + self._t

    def to_capture(self, points_mm) -> np.ndarray:
        """Map robot-frame points (mm, shape (3,) or (k, 3)) to capture units: the inverse map."""
        pts = np.asarray(points_mm, dtype=float)
        if pts.shape[-1:] != (3,) or pts.ndim > 2:
            raise ShapeError("The 'points_mm' parameter of CaptureTransform.to_capture must have "
                             f"shape (3,) or (k, 3); got {pts.shape}")
        return (pts - self._t) @ self._r / self.scale

    @classmethod
    def from_matrix(cls, rotation, translation, scale: float = 1000.0) -> "CaptureTransform":
        """Build from arrays: ``rotation`` (3, 3), ``translation`` (3,) in mm, ``scale`` mm/unit."""
        rot = as_array(rotation, "rotation", "CaptureTransform.from_matrix", (3, 3))
        trans = as_array(translation, "translation", "CaptureTransform.from_matrix", (3,))
        return cls(rotation=tuple(map(tuple, rot.tolist())), translation=tuple(trans.tolist()),
                   scale=scale)


@dataclasses.dataclass(frozen=True)
class CalibrationResult:
    """The outcome of a transform fit.

    Parameters
    ----------
    transform : CaptureTransform
        The fitted capture -> robot transform.
    residuals_mm : ndarray, shape (N,)
        Distance, mm, between each robot-frame point and its mapped capture point.
    capture_points : ndarray, shape (N, 3)
        The capture-frame points used (capture units).
    robot_points_mm : ndarray, shape (N, 3)
        The robot-frame points used, mm.
    """

    transform: CaptureTransform
    residuals_mm: np.ndarray
    capture_points: np.ndarray
    robot_points_mm: np.ndarray

    @property
    def rms_mm(self) -> float:
        """Root-mean-square residual, mm."""
        return float(np.sqrt(np.mean(self.residuals_mm ** 2)))

    @property
    def max_mm(self) -> float:
        """Largest residual, mm."""
        return float(np.max(self.residuals_mm))


def fit_capture_transform(capture_points, robot_points_mm, fit_scale: bool = False,
                          scale: float = 1000.0) -> CalibrationResult:
    """Least-squares similarity transform mapping capture points onto robot points (Umeyama).

    Minimises :math:`\\sum_i |q_i - (s R p_i + t)|^2` over rotations R, translations t and, when
    ``fit_scale`` is true, the scale s; the solution is closed-form (SVD of the cross-covariance),
    with the reflection guard that keeps det R = +1.

    Parameters
    ----------
    capture_points : array_like, shape (N, 3)
        Points measured in the capture frame, capture units (Motive: m).
    robot_points_mm : array_like, shape (N, 3)
        The same points in the robot frame, mm.
    fit_scale : bool
        Estimate s as well; otherwise s is fixed to ``scale``.
    scale : float
        The fixed scale, mm per capture unit, used when ``fit_scale`` is false.

    Returns
    -------
    CalibrationResult

    Raises
    ------
    ShapeError
        Arrays of different or wrong shapes, or fewer than 3 points.
    SingularMatrixError
        The points are (nearly) collinear, so the rotation is not determined.

    References
    ----------
    S. Umeyama, "Least-squares estimation of transformation parameters between two point
    patterns", IEEE Trans. PAMI 13(4), 1991.
    """
    owner = "fit_capture_transform"
    p = as_array(capture_points, "capture_points", owner, (None, 3))
    q = as_array(robot_points_mm, "robot_points_mm", owner, (None, 3))
    if p.shape != q.shape:
        raise ShapeError(f"The 'robot_points_mm' parameter of {owner} must have the shape of "
                         f"'capture_points' {p.shape}; got {q.shape}")
    if p.shape[0] < 3:
        raise ShapeError(f"The 'capture_points' parameter of {owner} must hold at least 3 points; "
                         f"got {p.shape[0]}")
    fixed_scale = check_positive(scale, "scale", owner)
    p_mean, q_mean = p.mean(axis=0), q.mean(axis=0)
    pc, qc = p - p_mean, q - q_mean
    spread = np.linalg.svd(pc, compute_uv=False)
    # Rank 2 is enough (a plane fixes the rotation once det = +1); rank 1 is a line: spin is free.
    if spread[1] <= 1e-9 * max(spread[0], 1e-300):
        raise SingularMatrixError(f"The 'capture_points' parameter of {owner} must not be "
                                  f"collinear; singular values of the centred points {spread!r}")
    cov = qc.T @ pc / p.shape[0]
    u, sig, vt = np.linalg.svd(cov)
    d = np.ones(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0.0:
        d[2] = -1.0
    rot = u @ np.diag(d) @ vt
    if fit_scale:
        var_p = np.sum(pc ** 2) / p.shape[0]
        s = float(np.sum(sig * d) / var_p)
        if not s > 0.0:
            raise SingularMatrixError(f"{owner}: the fitted scale is not positive ({s!r}); the "
                                      "point sets do not correspond")
    else:
        s = fixed_scale
    t = q_mean - s * rot @ p_mean
    transform = CaptureTransform.from_matrix(rot, t, s)
    residuals = np.linalg.norm(transform.to_robot(p) - q, axis=1)
    return CalibrationResult(transform=transform, residuals_mm=residuals, capture_points=p,
                             robot_points_mm=q)


class _FrameSource(Protocol):
    def read_frame(self, timeout_s: float | None = None): ...


def calibrate_transform(client: _FrameSource, command: Callable[[np.ndarray], None],
                        poses_u_rad: Sequence, robot_points_mm, settle_s: float = 1.0,
                        samples: int = 30, frame_timeout_s: float = 0.5,
                        fit_scale: bool = False, scale: float = 1000.0) -> CalibrationResult:
    """Fit the capture -> robot transform from a few commanded poses.

    For each pose, ``command(u)`` moves the servos, the routine waits ``settle_s`` (reading and
    discarding frames so that the socket buffer stays fresh), averages the capture-frame P of
    ``samples`` frames, and finally fits the transform to the pairs (averaged capture P,
    ``robot_points_mm[i]``) with :func:`fit_capture_transform`.

    Parameters
    ----------
    client : NatNetClient
        A connected client (anything with ``read_frame(timeout_s)`` returning frames that carry
        ``P_capture``, the point in capture units).
    command : callable
        ``command(u_rad)`` sends servo angles (rad, shape (3,)), e.g. ``ServoDriver.send``.
    poses_u_rad : sequence of array_like, each shape (3,)
        The servo poses to visit, rad; at least three whose P are not collinear.
    robot_points_mm : array_like, shape (N, 3)
        Where P lies in the robot frame at each pose, mm (measured, or predicted by a model
        whose error then enters the fit's residuals).
    settle_s : float
        Wait after each command before averaging, s.
    samples : int
        Frames averaged per pose.
    frame_timeout_s : float
        Longest wait for one frame, s.
    fit_scale : bool
        Estimate the scale too (see :func:`fit_capture_transform`).
    scale : float
        Fixed scale, mm per capture unit, when ``fit_scale`` is false.

    Returns
    -------
    CalibrationResult

    Raises
    ------
    HardwareTimeout
        No frame arrived within ``frame_timeout_s``.
    ShapeError, SingularMatrixError
        As :func:`fit_capture_transform`.
    """
    owner = "calibrate_transform"
    poses = [as_array(u, "poses_u_rad", owner, (3,)) for u in poses_u_rad]
    targets = as_array(robot_points_mm, "robot_points_mm", owner, (len(poses), 3))
    settle = check_nonnegative(settle_s, "settle_s", owner)
    timeout = check_positive(frame_timeout_s, "frame_timeout_s", owner)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ParameterError(f"The 'samples' parameter of {owner} must be an integer >= 1; "
                             f"got {samples!r}")
    measured = np.empty((len(poses), 3))
    for i, u in enumerate(poses):
        command(u)
        deadline = time.monotonic() + settle
        while time.monotonic() < deadline:
            client.read_frame(min(timeout, max(deadline - time.monotonic(), 0.0)))
        acc = np.zeros(3)
        for _ in range(samples):
            frame = client.read_frame(timeout)
            if frame is None:
                raise HardwareTimeout(f"{owner}: no motion-capture frame within {timeout} s at "
                                      f"pose {i} (u = {u.tolist()} rad)")
            acc += frame.P_capture
        measured[i] = acc / samples
    return fit_capture_transform(measured, targets, fit_scale=fit_scale, scale=scale)
