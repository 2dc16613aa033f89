"""Fit the capture -> robot transform on the robot itself: command a few poses, average P, fit.

:func:`calibrate_robot` opens the servo driver and the NatNet client of a robot configuration,
visits the ``[calibration]`` poses at the driver's rate limit, and fits the similarity transform
with :func:`softtripod.hardware.natnet.calibrate_transform` (Umeyama's least squares); the
servos end at the safe pose whatever happens. :func:`transform_toml` writes the result as the
``[mocap.transform]`` table to paste into the robot file.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..config import dumps_toml, from_dict, to_dict
from ..errors import ConfigError
from .config import RobotConfig
from .servo_driver import ServoDriver

__all__ = ["calibrate_robot", "transform_toml"]


def calibrate_robot(config: RobotConfig):
    """Visit the calibration poses and fit the capture -> robot transform.

    Parameters
    ----------
    config : RobotConfig
        Needs a ``[calibration]`` table; uses ``[servo]`` and ``[mocap]``.

    Returns
    -------
    softtripod.hardware.natnet.CalibrationResult
        The transform, its residuals (mm) and the averaged capture points.

    Raises
    ------
    ConfigError
        No ``[calibration]`` table, or a bad ``[mocap]`` table.
    HardwareTimeout, SerialLinkError
        The capture or the board does not answer.
    """
    from .natnet import NatNetClient, NatNetClientConfig, calibrate_transform

    cal = config.calibration
    if cal is None:
        raise ConfigError("missing table 'calibration' (poses_deg, points_mm) for --calibrate")
    mocap = from_dict(NatNetClientConfig, dict(config.mocap), "mocap")
    # The workspace box is in the robot frame, which the transform being fitted defines.
    mocap = dataclasses.replace(mocap, workspace_min_mm=None, workspace_max_mm=None)
    with ServoDriver(config.servo) as driver, NatNetClient(mocap) as client:
        return calibrate_transform(client, driver.move_to, np.radians(cal.poses_deg),
                                   cal.points_mm, settle_s=cal.settle_s, samples=cal.samples,
                                   fit_scale=cal.fit_scale)


def transform_toml(result) -> str:
    """The fitted transform as a ``[mocap.transform]`` TOML table, with the residuals as a comment.

    Parameters
    ----------
    result : softtripod.hardware.natnet.CalibrationResult
        Output of :func:`calibrate_robot`.
    """
    body = dumps_toml({"mocap": {"transform": to_dict(result.transform)}})
    return (f"# capture -> robot transform: rms residual {result.rms_mm:.3f} mm, "
            f"max {result.max_mm:.3f} mm over {len(result.residuals_mm)} poses\n" + body)
