"""A learned controller: Soft Actor-Critic on the tripod env, scored with the package's metrics.

``pip install 'softtripod[rl]'`` (Stable-Baselines3, which needs torch: install a CPU build of
torch first on a machine without a GPU). :func:`train_policy` trains SAC (Haarnoja et al.
2018: off-policy, continuous actions, sample-efficient, the usual first choice for a 3-D
continuous action) on ``softtripod/TripodTrack-v0`` with random smooth references, random pushes
and masses and, by default, domain randomisation, on the element-free plant. :func:`score_policy`
runs the trained policy, deterministic, on the paper's tracking reference (20 s) and on the
step-to-the-y-axis target of the paper's first experiment (2.5 s), on any plant (the FEM by
default), and scores P_true with :mod:`softtripod.simulation.metrics` (RMS and maximum error,
settling time in the experiments' 0.5 mm band), the metrics every other controller is scored
with. The step starts at t = 0 (the experiment's at 0.2 s, after a rest the policy does not
need).

Units: mm, s, rad.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..errors import MissingDependencyError, ParameterError
from ..simulation import metrics

__all__ = ["train_policy", "score_policy", "SCORE_STEP_MM", "SCORE_BAND_MM"]

#: The step of :func:`score_policy`'s reach run: 10 mm up the y axis from the rest point, as the
#: paper's first experiment (``paper/step_y.toml``), mm.
SCORE_STEP_MM = (0.0, 10.0, 0.0)
#: Settling band of the scores, mm (the experiments' ``metrics.band_mm``).
SCORE_BAND_MM = 0.5


def _sb3():
    try:
        import stable_baselines3
    except ImportError as exc:
        raise MissingDependencyError("the learned controller needs Stable-Baselines3: pip install "
                                     "'softtripod[rl]' (with a CPU build of torch)") from exc
    import torch
    # one thread: the networks are small (2 x 256), and torch's default of one thread per core
    # made each update tens of times slower on the shared 2-core machine
    torch.set_num_threads(1)
    return stable_baselines3


def train_policy(out, total_steps: int = 100_000, plant: str = "surrogate", randomise: bool = True,
                 disturbance: str | None = "random", seed: int = 0, progress=None) -> dict:
    """Train SAC on ``softtripod/TripodTrack-v0`` and save it to ``out`` (.zip).

    Parameters
    ----------
    out : str or Path
        The policy file to write (Stable-Baselines3's zip).
    total_steps : int
        Env steps of training (>= 1; one step is 8.33 ms of the kit).
    plant : str
        The training plant (:data:`softtripod.gym.PLANT_KINDS`; "surrogate" by default).
    randomise : bool
        Domain randomisation at each episode (:class:`softtripod.gym.Randomisation`).
    disturbance : None, "push", "mass" or "random"
        Perturbations during training.
    seed : int
        Seed of the env and of the learner.
    progress : callable(steps_done), optional
        Called every 1000 steps.

    Returns
    -------
    dict
        "path", "total_steps", "wall_s" (training time), "steps_per_s".
    """
    sb3 = _sb3()
    import gymnasium as gym

    from . import register_envs
    if not isinstance(total_steps, (int, np.integer)) or total_steps < 1:
        raise ParameterError(f"The 'total_steps' parameter of train_policy must be an integer >= 1; "
                             f"got {total_steps!r}")
    out = Path(out)
    register_envs()
    env = gym.make("softtripod/TripodTrack-v0", plant=plant, randomise=randomise,
                   disturbance=disturbance)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    model = sb3.SAC("MlpPolicy", env, seed=seed, verbose=0, learning_starts=min(1000, total_steps // 2),
                    device="cpu")
    callback = None
    if progress is not None:
        from stable_baselines3.common.callbacks import BaseCallback

        class _Progress(BaseCallback):
            def _on_step(self) -> bool:
                if self.num_timesteps % 1000 == 0:
                    progress(self.num_timesteps)
                return True
        callback = _Progress()
    tic = time.perf_counter()
    model.learn(total_timesteps=int(total_steps), callback=callback)
    wall = time.perf_counter() - tic
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.stem + ".partial.zip")
    model.save(tmp)
    tmp.replace(out)
    env.close()
    return {"path": str(out), "total_steps": int(total_steps), "wall_s": wall,
            "steps_per_s": total_steps / wall}


def _episode(policy, env, seed: int, options=None) -> dict:
    obs, _ = env.reset(seed=seed, options=options)
    u = env.unwrapped
    t, P, ref = [0.0], [u.P_true_mm], [obs[6:9].astype(float)]
    while True:
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        t.append(info["t_s"])
        P.append(u.P_true_mm)
        ref.append(u._ref[int(u._i[0])].copy())
        if truncated or info["diverged"]:
            break
    t, P, ref = np.array(t), np.array(P), np.array(ref)
    err = P - ref
    return {"rms_error_mm": metrics.rms_error(t, err), "max_error_mm": metrics.max_error(t, err),
            "settling_time_s": metrics.settling_time(t, err, SCORE_BAND_MM),
            "diverged": bool(info["diverged"])}


def score_policy(path, plant: str = "fem", mesh: str = "coarse", seed: int = 0) -> dict:
    """Score a policy saved by :func:`train_policy` on ``plant`` (mesh ``mesh``).

    Parameters
    ----------
    path : str or Path
        The policy file.
    plant : str
        The plant to score on ("fem" by default).
    mesh : str
        FEM mesh of the surrogate, reduced and FEM plants.
    seed : int
        Seed of the marker noise.

    Returns
    -------
    dict
        "tracking" (the paper's reference, 20 s) and "step_y" (10 mm up the y axis, 2.5 s):
        each "rms_error_mm", "max_error_mm", "settling_time_s" (0.5 mm band; inf if never),
        "diverged", of the true P.
    """
    sb3 = _sb3()
    import gymnasium as gym

    from . import register_envs
    register_envs()
    policy = sb3.SAC.load(str(path), device="cpu")
    track = gym.make("softtripod/TripodTrack-v0", plant=plant, mesh=mesh, reference="paper",
                     episode_s=20.0)
    out = {"tracking": _episode(policy, track, seed)}
    track.close()
    # the step: Track's reference replaced by a constant target below the rest point
    step = gym.make("softtripod/TripodReach-v0", plant=plant, mesh=mesh, episode_s=2.5, hold_s=2.5)
    obs, _ = step.reset(seed=seed, options={"u0": np.zeros(3)})
    target = step.unwrapped.P_true_mm + np.asarray(SCORE_STEP_MM)
    out["step_y"] = _episode(policy, step, seed, {"u0": np.zeros(3), "target": target})
    step.close()
    return out
