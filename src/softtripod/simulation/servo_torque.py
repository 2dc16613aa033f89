"""The SG90 under load: a position servo with a stall torque, a torque-speed line and gear compliance.

The kinematic :class:`~softtripod.simulation.servo.ServoModel` moves an arm at its no-load speed
whatever the silicone pulls. This model, used inside the FEM plants (``[plant] servo = "sg90"``),
lets the load act back. Its input ψ is the angle the pulse asks for (the kinematic servo's
angle, on the boards' whole-degree grid); its state is the arm's (and the clamp's) angle θ; the
load is τ, the torque the servo delivers to the clamp
(:meth:`~softtripod.fem.tripod.Tripod.clamp_torques`, positive along +u).

- **Pulse frame.** The servo's electronics read a new pulse every ``pulse_period_s`` (50 Hz): the
  target ψ is sampled at t = 0, 20 ms, 40 ms, ... and held in between.
- **Position loop.** Outside the dead band ``dead_band_rad`` the drive fraction is proportional
  to the error, s = clip((e - sign(e) b) / e_p', -1, 1), e = ψ - θ, saturating at full voltage
  beyond the band e_p' (inside the dead band s = 0: the motor is short-circuited, which brakes
  it). The gear train's compliance k_g is folded into that band, e_p' = e_p + τ_s / k_g: the
  static sag and the torque-speed line are those of a motor loop of band e_p behind a gear
  spring k_g, while the gear spring's own mode (the arm and clamp on k_g, far above the FEM
  step's band) is left out. Coupled explicitly, that stiff mode is unstable: the clamp's
  reaction to a sudden turn within one implicit step is about 1350 N.mm/rad on the coarse mesh,
  ten times its static stiffness.
- **Motor.** A DC motor's linear torque-speed line at drive fraction s, seen at the output:
  τ = τ_s (s - ω / ω_0), τ_s the stall torque and ω_0 the no-load speed. With the rotor's inertia
  neglected (the reflected inertia's time constant is below a millisecond), the output speed is
  ω = ω_0 (s - τ / τ_s): full speed at no load, zero at stall, and back-driven (ω < 0) when the
  silicone pulls harder than the drive can hold.
- **Holding.** At rest s = τ / τ_s, so the arm sits b + e_p τ / τ_s + τ / k_g from the
  commanded angle (in the sense of the load); past |τ| = τ_s no angle holds and the arm yields
  until the load falls to the stall torque.

The load that drives the model is the clamp's elastic torque (positions alone, weight included)
at the end of the previous internal step; the damping and inertial shares of the reaction, which
scale with 1 / h inside an implicit step and make the explicit coupling unstable, are logged but
not fed back. Over one internal step h the load τ is held at its value at the start of the step (the plant's
step is 1-10 ms; the loop's time constant e_p' / ω_0 is about 23 ms): the loop's gain per step,
ω_0 h k / τ_s with k the clamp's stiffness within a step, is about 0.3 at h = 4.2 ms.

Defaults (docs/simulation.md, "Servo torque"): stall torque 1.8 kgf.cm = 176.5 N.mm and
0.1 s per 60 deg at 4.8 V (TowerPro SG90 datasheet); dead band 10 us of pulse width (the same
datasheet) at the boards' 1900 us for 180 deg, i.e. +-0.47 deg; the proportional band (5 deg)
and the gear stiffness (2000 N.mm/rad: 5 deg of play at stall) are not published and are
assumptions, whose effect docs/simulation.md measures.

Units: rad, s, N.mm.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .._validation import as_vector
from ..errors import ParameterError

__all__ = ["TorqueServoConfig", "TorqueServo", "SG90_STALL_TORQUE_NMM", "SG90_NO_LOAD_SPEED_RAD_S"]

#: SG90 stall torque at 4.8 V, N.mm: 1.8 kgf.cm (TowerPro SG90 datasheet) = 1.8 x 9.80665 x 10.
SG90_STALL_TORQUE_NMM = 1.8 * 9.80665 * 10.0
#: SG90 no-load speed at 4.8 V, rad/s: 0.1 s per 60 deg (TowerPro SG90 datasheet).
SG90_NO_LOAD_SPEED_RAD_S = math.radians(60.0) / 0.1
#: Half the datasheet's 10 us dead band width at the boards' 1900 us per 180 deg, rad.
SG90_DEAD_BAND_RAD = math.radians(0.5 * 10.0 * 180.0 / 1900.0)


@dataclasses.dataclass(frozen=True)
class TorqueServoConfig:
    """Parameters of the loaded servo (all three servos share them).

    Parameters
    ----------
    stall_torque_Nmm : float
        Torque at zero speed and full drive, N.mm (> 0; 176.5, SG90 at 4.8 V).
    no_load_speed_rad_s : float
        Speed at zero torque and full drive, rad/s (> 0; 10.47 = 60 deg per 0.1 s).
    proportional_band_rad : float
        Error beyond the dead band at which the drive saturates, rad (> 0; 5 deg, assumed).
    dead_band_rad : float
        Half width of the error band without drive, rad (>= 0; 0.47 deg = 5 us of pulse).
    gear_stiffness_Nmm_rad : float
        Torsional stiffness of the gear train and horn, N.mm/rad (> 0; 2000, assumed; ``inf``
        for rigid gears).
    pulse_period_s : float
        Period of the servo's pulse frame, s (> 0; 0.02, 50 Hz).
    """

    stall_torque_Nmm: float = SG90_STALL_TORQUE_NMM
    no_load_speed_rad_s: float = SG90_NO_LOAD_SPEED_RAD_S
    proportional_band_rad: float = math.radians(5.0)
    dead_band_rad: float = SG90_DEAD_BAND_RAD
    gear_stiffness_Nmm_rad: float = 2000.0
    pulse_period_s: float = 0.02

    def __post_init__(self):
        owner = "TorqueServoConfig"
        for name in ("stall_torque_Nmm", "no_load_speed_rad_s", "proportional_band_rad",
                     "gear_stiffness_Nmm_rad", "pulse_period_s", "dead_band_rad"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"The '{name}' parameter of {owner} must be a number; "
                                     f"got {value!r}")
            value = float(value)
            ok = value >= 0 if name == "dead_band_rad" else value > 0
            if math.isnan(value) or not ok or (math.isinf(value)
                                                and name != "gear_stiffness_Nmm_rad"):
                rel = ">= 0" if name == "dead_band_rad" else "> 0"
                raise ParameterError(f"The '{name}' parameter of {owner} must be finite and "
                                     f"{rel}; got {value!r}")
            object.__setattr__(self, name, value)

    @property
    def effective_band_rad(self) -> float:
        """The position loop's band with the gear compliance folded in, e_p + τ_s / k_g, rad."""
        return self.proportional_band_rad + self.stall_torque_Nmm / self.gear_stiffness_Nmm_rad

    def holding_torque_Nmm(self, command_rad, arm_rad) -> np.ndarray:
        """Torque the servo holds at rest with the arm at ``arm_rad`` for the command
        ``command_rad`` (rad), N.mm: τ_s clip((e - sign(e) b) / e_p', -1, 1), 0 in the dead band."""
        e = np.asarray(command_rad, float) - np.asarray(arm_rad, float)
        drive = np.clip((e - np.sign(e) * self.dead_band_rad) / self.effective_band_rad, -1.0, 1.0)
        return self.stall_torque_Nmm * np.where(np.abs(e) <= self.dead_band_rad, 0.0, drive)

    def sag_rad(self, torque_Nmm) -> np.ndarray:
        """Static angle between the command and the arm that holds ``torque_Nmm``, rad.

        b + e_p τ / τ_s + τ / k_g (signed, N.mm in), for |τ| <= τ_s; at the stall torque's
        value beyond (no angle holds more).
        """
        tau = np.asarray(torque_Nmm, float)
        ratio = np.clip(tau / self.stall_torque_Nmm, -1.0, 1.0)
        return np.sign(tau) * self.dead_band_rad + self.effective_band_rad * ratio


class TorqueServo:
    """Three loaded servos: target angles (rad) and load torques (N.mm) in, arm angles out.

    Parameters
    ----------
    config : TorqueServoConfig, optional
        Servo parameters (SG90 defaults).
    """

    def __init__(self, config: TorqueServoConfig | None = None):
        self.config = TorqueServoConfig() if config is None else config

    def reset(self, arm_rad, torque_Nmm, target_rad=None) -> None:
        """Start holding: arms at ``arm_rad`` (rad, (3,)) under ``torque_Nmm`` (N.mm, (3,)).

        The pulse clock starts at 0 with the target ``target_rad`` (default: the command that
        holds the arms there under that torque, :meth:`TorqueServoConfig.sag_rad` above them).
        """
        c = self.config
        arm = as_vector(arm_rad, "arm_rad", "TorqueServo.reset", 3)
        tau = as_vector(torque_Nmm, "torque_Nmm", "TorqueServo.reset", 3)
        self.angle = arm.copy()
        self.target = arm + c.sag_rad(tau)
        if target_rad is not None:
            self.target = as_vector(target_rad, "target_rad", "TorqueServo.reset", 3).copy()
        self.torque = tau.copy()
        self.time = 0.0
        self._next_pulse = c.pulse_period_s

    def arm(self) -> np.ndarray:
        """Arm angles, rad, (3,)."""
        return self.angle.copy()

    def advance(self, command_rad, torque_Nmm, h: float) -> np.ndarray:
        """Advance by ``h`` s under the load ``torque_Nmm`` (N.mm, (3,), held over the step).

        ``command_rad`` (rad, (3,)) is the pulse now; it becomes the target at the pulse frames
        that fall within the step. Returns the arm angles at the end, rad, (3,).
        """
        c = self.config
        tau = np.asarray(torque_Nmm, float)
        t_end = self.time + h
        t = self.time
        # Pulses within the step: split it there, the new target from the pulse's instant on.
        while self._next_pulse <= t_end + 1e-12:
            self._move(tau, self._next_pulse - t)
            t = self._next_pulse
            self.target = np.asarray(command_rad, float).copy()
            self._next_pulse += c.pulse_period_s
        self._move(tau, t_end - t)
        self.time = t_end
        self.torque = tau.copy()
        return self.arm()

    def _move(self, tau: np.ndarray, h: float) -> None:
        """θ for ``h`` s at constant load, in sub-steps of at most ``_SUBSTEP_S``.

        Within the proportional band each sub-step is exact (an exponential towards the band's
        fixed point ψ - sign(e) b - e_p' τ / τ_s); saturated or in the dead band the speed is
        constant. A sub-step that crosses a band's edge is off by at most ω_0 ``_SUBSTEP_S``
        (0.06 deg).
        """
        if h <= 0.0:
            return
        c = self.config
        w0, ep, b = c.no_load_speed_rad_s, c.effective_band_rad, c.dead_band_rad
        n = max(1, math.ceil(h / _SUBSTEP_S - 1e-9))
        d = h / n
        decay = math.exp(-w0 / ep * d)
        for i in range(3):
            load = float(tau[i]) / c.stall_torque_Nmm
            psi = float(self.target[i])
            theta = float(self.angle[i])
            for _ in range(n):
                e = psi - theta
                mag = abs(e)
                if mag <= b:
                    theta -= w0 * load * d
                elif mag >= b + ep:
                    theta += w0 * ((1.0 if e > 0 else -1.0) - load) * d
                else:
                    fixed = psi - (b if e > 0 else -b) - ep * load
                    theta = fixed + (theta - fixed) * decay
            self.angle[i] = theta


#: Largest sub-step of the servo's motion, s.
_SUBSTEP_S = 1e-4
