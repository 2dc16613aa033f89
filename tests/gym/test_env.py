"""The Gymnasium environments: API conformance, determinism, vector envs, the compiled loop."""

import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

import softtripod.gym  # noqa: E402,F401  (registers the environments)
from softtripod.errors import ParameterError  # noqa: E402
from softtripod.gym import ENV_IDS, TripodReachEnv  # noqa: E402
from softtripod.gym import env as env_module  # noqa: E402
from softtripod.gym.frame_loop import PythonLoop  # noqa: E402

from ..simulation.surrogate_fixtures import analytic_model  # noqa: E402


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_check_env_passes_without_warnings(env_id):
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def _rollout(env, seed, n=60):
    obs, _ = env.reset(seed=seed)
    actions = np.random.default_rng(seed).uniform(-1, 1, (n, 3)).astype(np.float32)
    out = [obs]
    rewards = []
    for a in actions:
        obs, r, terminated, truncated, _ = env.step(a)
        out.append(obs)
        rewards.append(r)
        if terminated or truncated:
            break
    return np.array(out), np.array(rewards)


@pytest.mark.parametrize("kwargs", [{}, {"disturbance": "random", "randomise": True},
                                    {"action_mode": "increment", "disturbance": "push"}])
def test_reset_seed_is_deterministic(kwargs):
    a = gym.make("softtripod/TripodTrack-v0", **kwargs)
    b = gym.make("softtripod/TripodTrack-v0", **kwargs)
    obs_a, rew_a = _rollout(a, 7)
    obs_b, rew_b = _rollout(b, 7)
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(rew_a, rew_b)
    obs_c, _ = _rollout(a, 8)
    assert not np.array_equal(obs_a, obs_c)
    # the same env, reset again with the first seed, repeats its first episode
    np.testing.assert_array_equal(_rollout(a, 7)[0], obs_a)


def test_make_vec_steps_a_batch():
    envs = gym.make_vec("softtripod/TripodReach-v0", num_envs=3, vectorization_mode="sync")
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (3, 12) and obs.dtype == np.float32
    for _ in range(5):
        obs, rew, term, trunc, info = envs.step(envs.action_space.sample())
    assert obs.shape == (3, 12) and rew.shape == (3,) and np.all(np.isfinite(rew))
    assert len({tuple(o) for o in obs}) == 3   # each sub-env has its own seed
    envs.close()


def test_compiled_and_python_loops_give_the_same_episode(monkeypatch):
    compiled = TripodReachEnv(disturbance="push")
    obs_c, rew_c = _rollout(compiled, 3, 80)
    monkeypatch.setattr(env_module, "make_loop", lambda plant, *args: PythonLoop(plant, *args))
    python = TripodReachEnv(disturbance="push")
    obs_p, rew_p = _rollout(python, 3, 80)
    assert python._fn is None and compiled._fn is not None
    np.testing.assert_allclose(obs_p, obs_c, rtol=0, atol=1e-4)   # float32 observations
    np.testing.assert_allclose(rew_p, rew_c, rtol=1e-9, atol=1e-9)


def test_observation_reward_and_actions_mean_what_the_docs_say():
    env = TripodReachEnv(noise_mm=0.0)
    obs, _ = env.reset(seed=1, options={"u0": [0.0, 0.0, 0.0], "target": [0.0, 40.0, 0.0]})
    np.testing.assert_allclose(obs[6:9], [0.0, 40.0, 0.0])
    np.testing.assert_allclose(obs[9:12], 0.0, atol=1e-7)
    rest = -env._centre / env._half           # the action of the rest pose in "angle" mode
    for _ in range(200):
        obs, reward, *_ = env.step(np.full(3, rest, np.float32))
    error = np.linalg.norm(obs[:3] - obs[6:9])
    assert reward == pytest.approx(-error / 10.0, rel=1e-5)   # a constant action costs nothing
    np.testing.assert_allclose(obs[:3], env.P_true_mm, atol=0.05)   # settled, no noise
    np.testing.assert_allclose(obs[3:6], 0.0, atol=0.5)
    # increment mode: a zero action holds the command
    inc = TripodReachEnv(action_mode="increment", noise_mm=0.0)
    inc.reset(seed=2, options={"u0": [0.2, 0.1, 0.0]})
    for _ in range(50):
        obs, *_ = inc.step(np.zeros(3, np.float32))
    np.testing.assert_allclose(obs[9:12], [0.2, 0.1, 0.0], atol=1e-6)


def test_reach_terminates_when_held_on_target():
    env = TripodReachEnv(noise_mm=0.0, hold_s=0.1)
    env.reset(seed=4, options={"u0": [0.1, 0.1, 0.1]})
    target = env.P_true_mm
    env.reset(seed=4, options={"u0": [0.1, 0.1, 0.1], "target": target})
    hold = (0.1 - env._centre) / env._half
    steps = 0
    terminated = False
    while not terminated and steps < 100:
        *_, terminated, truncated, info = env.step(np.full(3, hold))
        steps += 1
    assert terminated and info["error_mm"] < 1.0
    assert steps == env.hold_steps + 1


def test_bad_input_is_refused():
    with pytest.raises(ParameterError, match="plant"):
        TripodReachEnv(plant="sofa")
    with pytest.raises(ParameterError, match="latency_s"):
        TripodReachEnv(latency_s=0.02)
    with pytest.raises(ParameterError, match="randomise"):
        TripodReachEnv(plant="reduced", randomise=True)
    env = TripodReachEnv()
    with pytest.raises(ParameterError, match="before reset"):
        env.step(np.zeros(3))
    env.reset(seed=0)
    with pytest.raises(ParameterError, match="finite"):
        env.step(np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(ParameterError, match="3 elements"):
        env.step(np.zeros(4))
    with pytest.raises(ParameterError, match="reset options"):
        env.reset(options={"speed": 1})


def test_rgb_array_draws_the_tripod():
    env = gym.make("softtripod/TripodReach-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (480, 480, 3)
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 20   # a drawing, not a blank canvas


def test_surrogate_plant_runs_compiled_and_deterministic():
    def make():
        env = TripodReachEnv(plant="surrogate", disturbance="mass")
        env._surrogate_model = analytic_model()   # no FEM training in this test
        return env
    a, b = make(), make()
    obs_a, _ = _rollout(a, 5)
    obs_b, _ = _rollout(b, 5)
    assert a._fn is not None
    np.testing.assert_array_equal(obs_a, obs_b)
    assert np.all(np.isfinite(obs_a))


def test_randomised_surrogate_warns_once_per_kind_of_extrapolation():
    from softtripod.simulation.surrogate_plant import SurrogateExtrapolationWarning
    env = TripodReachEnv(plant="surrogate", randomise=True)
    env._surrogate_model = analytic_model()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for seed in range(6):
            env.reset(seed=seed)
    messages = [str(w.message) for w in caught if w.category is SurrogateExtrapolationWarning]
    assert 1 <= len(messages) <= 2            # young_kPa and damping, each said once
    assert len({m.split("=")[0] for m in messages}) == len(messages)
