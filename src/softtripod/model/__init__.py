"""Models of the top point P: the nominal linear model (2)-(3)."""

from .nominal import PAPER_A_P1, PAPER_A_P2, PAPER_B_PER_DEG, NominalModel

__all__ = ["NominalModel", "PAPER_A_P1", "PAPER_A_P2", "PAPER_B_PER_DEG"]
from .frame import (CONSTRUCTION_SERVO_RADIUS_MM, GRAVITY_MM_S2, MOTOR_AZIMUTHS_RAD,
                    SERVO_HEIGHT_MM, SERVO_RADIUS_MM, motor_positions, zone_direction)

__all__ += ["CONSTRUCTION_SERVO_RADIUS_MM", "GRAVITY_MM_S2", "MOTOR_AZIMUTHS_RAD", "SERVO_HEIGHT_MM", "SERVO_RADIUS_MM",
            "motor_positions", "zone_direction"]
