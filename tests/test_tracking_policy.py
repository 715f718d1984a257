"""TrackingErrorExtractor: the tracking errors handed to the network, and the shipped configs that
name them pointing at the right parts of each env's observation."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
import yaml
from gymnasium import spaces

import arm_envs  # noqa: F401  (registers the ids)
from baselines.config import CONFIG_DIR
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


def test_a_bad_error_scale_is_refused():
    box = spaces.Box(-np.inf, np.inf, shape=(6,), dtype=np.float64)
    for scale in (0.0, -1.0, float("nan"), True):
        with pytest.raises(ValueError, match="error_scale must be a positive number"):
            TrackingErrorExtractor(box, pairs=[[3, 0, 2]], error_scale=scale)


def _tracking_entries() -> list[tuple[str, str, dict]]:
    entries = []
    for path in sorted(CONFIG_DIR.glob("*.yml")):
        for env_id, entry in (yaml.safe_load(path.read_text()) or {}).items():
            if isinstance(entry, dict) and str(entry.get("policy", "")).endswith(
                "TrackingErrorPolicy"
            ):
                entries.append((path.name, env_id, entry))
    return entries


TRACKING_ENTRIES = _tracking_entries()


def test_the_shipped_configs_use_the_tracking_policy():
    names = {(name, env_id) for name, env_id, _ in TRACKING_ENTRIES}
    assert {
        ("ppo.yml", "ArmTrack-v0"),
        ("ppo.yml", "ArmImpedance-v0"),
        ("ppo_track_task.yml", "ArmTrack-v0"),
    } <= names


@pytest.mark.parametrize(
    ("name", "env_id", "entry"), TRACKING_ENTRIES, ids=[f"{n}-{e}" for n, e, _ in TRACKING_ENTRIES]
)
def test_each_config_names_its_envs_tracking_errors_and_no_normalisation(name, env_id, entry):
    """The pairs of a shipped entry are the (reference, measured) pairs of its env's layout, and
    the observation is not normalised (VecNormalize would scale the two by different
    statistics: their difference would no longer be the error)."""
    env = gym.make(env_id, **entry.get("env_kwargs", {}))
    reference = getattr(env.unwrapped.task, "reference", "task")
    expected = pairs_of(env, ERROR_NAMES[reference])
    assert entry["policy_kwargs"]["features_extractor_kwargs"]["pairs"] == expected
    assert entry.get("normalize", False) is False
