"""TrackingErrorExtractor: the tracking errors handed to the network, and the configs that name
them pointing at the right parts of each env's observation."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces

import arm_envs  # noqa: F401  (registers the ids)
from baselines.rl.agents import TrackingErrorExtractor, TrackingErrorPolicy

#: The error pairs an agent of each task needs: (reference, measured) names of the layout.
ERROR_NAMES = {
    "joint": (("q_ref", "q"), ("dq_ref", "dq")),
    "task": (("ee_pos_ref", "ee_pos"), ("ee_vel_ref", "ee_vel")),
}


def pairs_of(env: gym.Env, names: tuple[tuple[str, str], ...]) -> list[list[int]]:
    layout = env.unwrapped.task.observation_layout
    return [
        [layout[ref].start, layout[measured].start, layout[ref].stop - layout[ref].start]
        for ref, measured in names
    ]


def test_the_extractor_appends_reference_minus_measured_scaled():
    box = spaces.Box(-np.inf, np.inf, shape=(6,), dtype=np.float64)
    extractor = TrackingErrorExtractor(box, pairs=[[3, 0, 2]], error_scale=10.0)
    assert extractor.features_dim == 8
    obs = th.tensor([[1.0, 2.0, 9.0, 1.5, 1.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    features = extractor(obs)
    np.testing.assert_allclose(features[:, :6].numpy(), obs.numpy())  # passed through
    np.testing.assert_allclose(features[0, 6:].numpy(), [5.0, -10.0])  # (1.5-1, 1-2) * 10
    np.testing.assert_allclose(features[1, 6:].numpy(), [0.0, 0.0])


@pytest.mark.parametrize(
    ("pairs", "message"),
    [
        ([], "at least one pair"),
        ([[0, 1]], "triples"),
        ([[4, 0, 3]], "does not fit an observation of size 6"),
        ([[0, 3, 0]], "does not fit"),
        ([[-1, 3, 2]], "does not fit"),
    ],
)
def test_bad_pairs_are_refused(pairs, message):
    box = spaces.Box(-np.inf, np.inf, shape=(6,), dtype=np.float64)
    with pytest.raises(ValueError, match=message):
        TrackingErrorExtractor(box, pairs=pairs)


def test_a_dict_observation_is_refused():
    goal = spaces.Box(-1.0, 1.0, shape=(3,))
    with pytest.raises(ValueError, match="flat Box observation"):
        TrackingErrorExtractor(spaces.Dict({"a": goal}), pairs=[[0, 0, 1]])


@pytest.mark.parametrize(
    ("env_id", "kwargs", "reference"),
    [
        ("ArmTrack-v0", {"reference": "joint"}, "joint"),
        ("ArmTrack-v0", {"reference": "task"}, "task"),
        ("ArmImpedance-v0", {}, "task"),
    ],
)
def test_the_errors_match_the_env_layout(env_id, kwargs, reference):
    """On a real observation the appended features are exactly the task's tracking errors."""
    env = gym.make(env_id, **kwargs)
    obs, _ = env.reset(seed=3)
    for _ in range(5):
        obs, *_ = env.step(env.action_space.sample())
    pairs = pairs_of(env, ERROR_NAMES[reference])
    extractor = TrackingErrorExtractor(env.observation_space, pairs=pairs, error_scale=1.0)
    features = extractor(th.as_tensor(obs[None], dtype=th.float32))[0].numpy()
    layout = env.unwrapped.task.observation_layout
    expected = np.concatenate([obs[layout[r]] - obs[layout[m]] for r, m in ERROR_NAMES[reference]])
    np.testing.assert_allclose(features[obs.size :], expected, rtol=1e-6, atol=1e-6)


def test_the_policy_uses_the_extractor():
    env = gym.make("ArmTrack-v0", reference="joint")
    pairs = pairs_of(env, ERROR_NAMES["joint"])
    policy = TrackingErrorPolicy(
        env.observation_space,
        env.action_space,
        lambda _: 3e-4,
        features_extractor_kwargs={"pairs": pairs},
    )
    assert isinstance(policy.features_extractor, TrackingErrorExtractor)
    assert policy.features_extractor.pairs == [tuple(p) for p in pairs]
