"""``softtripod robot --excite``: the open-loop player of the calibration excitation."""

from __future__ import annotations

import dataclasses

__all__ = ["excitation_player"]


def excitation_player(config, scale: float = 1.0, duration_s: float | None = None):
    """The :class:`~softtripod.identification.kit_excitation.SignalPlayer` of ``robot --excite``
    and the run's duration (the signal's plus 2.5 s; ``duration_s`` overrides it, s).

    Raises
    ------
    ConfigError
        A scale outside (0, 2], or a signal leaving the robot file's ``[servo] limits_deg``.
    """
    from ..errors import ConfigError, ParameterError
    from ..identification.kit_excitation import TWIN_EXCITATION, SignalPlayer

    if not 0.0 < scale <= 2.0:
        raise ConfigError(f"--excite-scale must be in (0, 2]; got {scale!r}")
    signal = dataclasses.replace(TWIN_EXCITATION, step_deg=TWIN_EXCITATION.step_deg * scale,
                                 centre_deg=TWIN_EXCITATION.centre_deg * scale,
                                 amplitude_deg=TWIN_EXCITATION.amplitude_deg * scale)
    try:
        signal.check_within(config.servo.limits_deg)
    except ParameterError as exc:
        raise ConfigError(f"--excite: {exc}; lower --excite-scale") from exc
    return SignalPlayer(signal), (signal.duration_s + 2.5 if duration_s is None else duration_s)
