"""Gymnasium environments of the tripod kit (``pip install 'softtripod[gym]'``).

Importing this module registers ``softtripod/TripodReach-v0`` and ``softtripod/TripodTrack-v0``::

    import gymnasium as gym
    import softtripod.gym  # noqa: F401  (registers the environments)

    env = gym.make("softtripod/TripodReach-v0", plant="surrogate", randomise=True)
    envs = gym.make_vec("softtripod/TripodTrack-v0", num_envs=8)

(``gym.make("softtripod.gym:softtripod/TripodReach-v0")`` imports it on the way.) The spaces,
reward and termination are documented in :mod:`softtripod.gym.env`.
"""

from __future__ import annotations

from ..errors import MissingDependencyError

try:
    import gymnasium
except ImportError as exc:  # pragma: no cover - depends on the installed extras
    raise MissingDependencyError("softtripod.gym needs gymnasium: pip install 'softtripod[gym]'") from exc

from .env import TripodEnv, TripodReachEnv, TripodTrackEnv
from .plants import PLANT_KINDS, Physics, Randomisation

__all__ = ["TripodEnv", "TripodReachEnv", "TripodTrackEnv", "Randomisation", "Physics",
           "PLANT_KINDS", "ENV_IDS", "register_envs"]

#: The registered environment ids.
ENV_IDS = ("softtripod/TripodReach-v0", "softtripod/TripodTrack-v0")


def register_envs() -> None:
    """Register the environments with Gymnasium (idempotent)."""
    for env_id, cls in zip(ENV_IDS, ("TripodReachEnv", "TripodTrackEnv")):
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=f"softtripod.gym.env:{cls}")


register_envs()
