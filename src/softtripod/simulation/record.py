"""The tidy record of one closed-loop run: arrays, CSV round trip, metrics.

One row per controller update (and one for the controller's reset on the first frame). Column
names carry their units; the CSV is written row by row and flushed, so a crash or an interrupted
run leaves a readable file. The servo columns ``u{1,2,3}_{cmd,applied,feedback}_rad`` hold the
package's servo angle u of :mod:`softtripod.model.angles`: rad from the kit's rest pose (arm
horizontal, pointing outwards; SOFA's ``angleIn`` = u - 1.4965 rad), positive when the arm tip
turns up and P rises.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import re
from pathlib import Path

import numpy as np

from ..errors import DataFileError
from . import metrics as _m

__all__ = ["RunResult", "DIAGNOSTIC_UNITS"]

_AXES = ("x", "y", "z")
#: Units of the controllers' usual diagnostics, for column names.
DIAGNOSTIC_UNITS = {"P_hat": "mm", "P_dot_hat": "mm_s", "P_ddot_hat": "mm_s2", "d_hat": "mm_s2",
                    "e": "mm", "e_dot": "mm_s", "u_raw": "rad", "z": "mm", "s": "mm_s",
                    "tau": "Nmm", "u_clamp": "rad"}
#: Signals indexed by servo (1-3) rather than by axis (x, y, z).
_PER_SERVO = ("tau", "u_clamp")
_DIAG_RE = re.compile(r"^(?P<name>.+)_(?P<axis>x|y|z|\d+)(?:_(?P<unit>mm|mm_s|mm_s2|rad|Nmm))?$")


def _fixed_columns() -> list[str]:
    cols = ["t_s", "t_capture_s"]
    cols += [f"{a}_true_mm" for a in _AXES] + [f"{a}_meas_mm" for a in _AXES]
    cols += [f"{a}_ref_mm" for a in _AXES] + [f"v{a}_ref_mm_s" for a in _AXES]
    cols += [f"a{a}_ref_mm_s2" for a in _AXES]
    for kind in ("cmd", "applied", "feedback"):
        cols += [f"u{i}_{kind}_rad" for i in (1, 2, 3)]
    return cols


_FIXED = _fixed_columns()


def _diag_columns(name: str, width: int) -> list[str]:
    unit = DIAGNOSTIC_UNITS.get(name)
    if name in _PER_SERVO and width == 3:
        labels = ("1", "2", "3")
    else:
        labels = _AXES if width == 3 else [str(i) for i in range(width)]
    return [f"{name}_{lab}" + (f"_{unit}" if unit else "") for lab in labels]


@dataclasses.dataclass
class RunResult:
    """What a closed-loop run produced (SI-mm units: mm, s, rad).

    Parameters
    ----------
    t : ndarray, shape (N,)
        Time of each controller update, s.
    t_capture : ndarray, shape (N,)
        Capture time of the measurement the controller used, s.
    P_true : ndarray, shape (N, 3)
        True P at ``t``, mm.
    P_meas : ndarray, shape (N, 3)
        The measurement the controller used, mm.
    reference : ndarray, shape (N, 3, 3)
        P_r, P_r', P_r'' at ``t`` (mm, mm/s, mm/s^2).
    u_cmd : ndarray, shape (N, 3)
        Controller output (unrounded), rad from the kit's rest pose (:mod:`softtripod.model.angles`).
    u_applied : ndarray, shape (N, 3)
        Servo angle applied at ``t``, rad from the rest pose (on the servo's grid).
    u_feedback : ndarray, shape (N, 3)
        The ``u_applied`` argument the controller received (angle at the capture time), rad from
        the rest pose.
    diagnostics : dict of str to ndarray (N, k)
        The controller's internal signals (``P_hat``, ``d_hat``, ...); NaN where absent.
    meta : dict
        Run facts: ``dt_s``, ``step_times`` (None for a moving reference), ``release_times``,
        ``disturbance_start_s``, ``u_min``, ``u_max``, ``frames``, ``frames_dropped``, ...
    """

    t: np.ndarray
    t_capture: np.ndarray
    P_true: np.ndarray
    P_meas: np.ndarray
    reference: np.ndarray
    u_cmd: np.ndarray
    u_applied: np.ndarray
    u_feedback: np.ndarray
    diagnostics: dict = dataclasses.field(default_factory=dict)
    meta: dict = dataclasses.field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.t.size)

    @property
    def error(self) -> np.ndarray:
        """True P minus the reference position, mm, (N, 3)."""
        return self.P_true - self.reference[:, 0]

    def columns(self) -> list[str]:
        """CSV column names, units in the names."""
        cols = list(_FIXED)
        for name, arr in self.diagnostics.items():
            cols += _diag_columns(name, arr.shape[1])
        return cols

    def table(self) -> np.ndarray:
        """All columns as one (N, C) float array, in :meth:`columns` order."""
        parts = [self.t[:, None], self.t_capture[:, None], self.P_true, self.P_meas,
                 self.reference[:, 0], self.reference[:, 1], self.reference[:, 2],
                 self.u_cmd, self.u_applied, self.u_feedback]
        parts += [np.asarray(a, float) for a in self.diagnostics.values()]
        return np.hstack(parts) if len(self) else np.zeros((0, len(self.columns())))

    def to_csv(self, path) -> Path:
        """Write the record as CSV (header with units; rows flushed every 256 lines). Returns the path."""
        path = Path(path)
        data = self.table()
        with path.open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(self.columns())
            for i, row in enumerate(data):
                writer.writerow(["nan" if not math.isfinite(v) else repr(float(v)) for v in row])
                if i % 256 == 255:
                    fh.flush()
            fh.flush()
        return path

    @classmethod
    def from_csv(cls, path) -> "RunResult":
        """Read a log written by :meth:`to_csv` (``meta`` is empty). Raises ``DataFileError``."""
        path = Path(path)
        try:
            with path.open(newline="") as fh:
                rows = list(csv.reader(fh))
        except OSError as exc:
            raise DataFileError(f"{path}: cannot read ({exc})") from exc
        if not rows:
            raise DataFileError(f"{path}: empty file")
        header = rows[0]
        if header[:len(_FIXED)] != _FIXED:
            raise DataFileError(f"{path}: line 1: not a softtripod run log (expected columns "
                                f"{', '.join(_FIXED[:3])}, ...)")
        try:
            data = np.array([[float(v) for v in r] for r in rows[1:]], float).reshape(-1, len(header))
        except ValueError as exc:
            raise DataFileError(f"{path}: malformed row ({exc})") from exc
        c = {name: i for i, name in enumerate(header)}

        def block(names):
            return data[:, [c[n] for n in names]]

        diagnostics: dict[str, list[int]] = {}
        for name in header[len(_FIXED):]:
            match = _DIAG_RE.match(name)
            if not match:
                raise DataFileError(f"{path}: line 1: unrecognised column {name!r}")
            diagnostics.setdefault(match["name"], []).append(c[name])
        reference = np.stack([block([f"{a}_ref_mm" for a in _AXES]),
                              block([f"v{a}_ref_mm_s" for a in _AXES]),
                              block([f"a{a}_ref_mm_s2" for a in _AXES])], axis=1)
        return cls(t=data[:, c["t_s"]], t_capture=data[:, c["t_capture_s"]],
                   P_true=block([f"{a}_true_mm" for a in _AXES]),
                   P_meas=block([f"{a}_meas_mm" for a in _AXES]), reference=reference,
                   u_cmd=block([f"u{i}_cmd_rad" for i in (1, 2, 3)]),
                   u_applied=block([f"u{i}_applied_rad" for i in (1, 2, 3)]),
                   u_feedback=block([f"u{i}_feedback_rad" for i in (1, 2, 3)]),
                   diagnostics={k: data[:, v] for k, v in diagnostics.items()})

    def metrics(self, band_mm: float = 0.5, start_s: float | None = None,
                release_s: float | None = None, steady_window_s: float = 0.5,
                transient_s: float = 0.0) -> dict:
        """The standard metrics of :mod:`softtripod.simulation.metrics`, JSON-ready (None = n/a).

        Parameters
        ----------
        band_mm : float
            Settling band, mm.
        start_s : float, optional
            When the step starts, s (default: the last step time in ``meta``, else 0). Settling
            time and overshoot apply only to set-point references (``meta['step_times']`` not None).
        release_s : float, optional
            Release time of a temporary perturbation, s (default: the last one in ``meta``); the
            recovery time is counted from it and is None without one.
        steady_window_s : float
            Final window of the steady-state error, s.
        transient_s : float
            Time excluded after ``start_s`` from the RMS error and the peak error, s (>= 0).

        Returns
        -------
        dict
            ``settling_time_s``, ``overshoot_mm``, ``iae_mm_s``, ``rms_error_mm``, ``max_error_mm``,
            ``recovery_time_s``, ``steady_state_error_mm``, ``saturated_fraction``; with a
            logged servo torque (``tau``, the FEM plants) also ``peak_torque_Nmm``,
            ``rms_torque_Nmm`` (the most loaded servo's) and both over the SG90's stall torque
            (``peak_torque_over_stall``, ``rms_torque_over_stall``).
        """
        t, err = self.t, self.error
        steps = self.meta.get("step_times", ())
        if start_s is None:
            start_s = float(steps[-1]) if steps else 0.0
        if release_s is None:
            releases = self.meta.get("release_times") or ()
            release_s = float(releases[-1]) if releases else None
        out = {key: None for key in ("settling_time_s", "overshoot_mm", "recovery_time_s")}
        if steps is not None and len(self):
            out["settling_time_s"] = _m.settling_time(t, err, band_mm, start_s=start_s)
            after = t >= start_s
            target = self.reference[-1, 0]
            before = np.flatnonzero(t < start_s)
            initial = self.reference[before[-1], 0] if before.size else self.P_true[0]
            if after.any() and np.linalg.norm(target - initial) > 0:
                out["overshoot_mm"] = _m.overshoot(self.P_true[after], target, initial)
        if release_s is not None:
            out["recovery_time_s"] = _m.recovery_time(t, err, release_s, band_mm)
        peak_from = self.meta.get("disturbance_start_s")
        peak_from = start_s + transient_s if peak_from is None else float(peak_from)
        out["iae_mm_s"] = _m.iae(t, err, start_s=start_s)
        out["rms_error_mm"] = _m.rms_error(t, err, start_s=start_s + transient_s)
        out["max_error_mm"] = _m.max_error(t, err, start_s=peak_from)
        out["steady_state_error_mm"] = _m.steady_state_error(t, err, steady_window_s)
        if "u_min" in self.meta and "u_max" in self.meta:
            out["saturated_fraction"] = _m.saturated_fraction(self.u_cmd, self.meta["u_min"],
                                                              self.meta["u_max"])
        else:
            out["saturated_fraction"] = None
        tau = self.diagnostics.get("tau")
        if tau is not None and np.isfinite(tau).any():
            # The servos' load (FEM plants): largest |torque| and RMS torque over the run, N.mm,
            # of the most loaded servo, and both against the SG90's stall torque.
            from .servo_torque import SG90_STALL_TORQUE_NMM
            rows = np.isfinite(tau).all(axis=1)
            mag = np.abs(tau[rows])
            out["peak_torque_Nmm"] = float(mag.max())
            out["rms_torque_Nmm"] = float(np.sqrt(np.mean(mag ** 2, axis=0)).max())
            out["peak_torque_over_stall"] = out["peak_torque_Nmm"] / SG90_STALL_TORQUE_NMM
            out["rms_torque_over_stall"] = out["rms_torque_Nmm"] / SG90_STALL_TORQUE_NMM
        return {k: _m.to_json_value(v) for k, v in out.items()}
