"""The native vector env: Gymnasium's vector checks, autoreset, seeding, and N single envs."""

import os

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence

import arm_envs  # noqa: F401
from arm_envs import ENV_IDS
from arm_envs.vector import ArmVectorEnv


def make_vec(env_id: str, n: int, **kwargs) -> ArmVectorEnv:
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def vec_and_singles(env_id: str, n: int, seed: int, **kwargs) -> tuple[ArmVectorEnv, list]:
    """A vector env of n arms and n single (unwrapped) envs reset alike: arm i with seed + i
    (`kwargs` go to both, but num_threads to the vector env only)."""
    vec = make_vec(env_id, n, **kwargs)
    kwargs = {key: value for key, value in kwargs.items() if key != "num_threads"}
    singles = [gym.make(env_id, **kwargs).unwrapped for _ in range(n)]
    vec.reset(seed=seed)
    for i, env in enumerate(singles):
        env.reset(seed=seed + i)
    return vec, singles


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_spaces_and_shapes(env_id):
    vec = make_vec(env_id, 3)
    single = gym.make(env_id)
    assert vec.single_observation_space == single.observation_space
    assert vec.single_action_space == single.action_space
    obs, _ = vec.reset(seed=0)
    assert vec.observation_space.contains(obs)
    obs, rewards, terminated, truncated, _ = vec.step(vec.action_space.sample())
    assert vec.observation_space.contains(obs)
    assert rewards.shape == terminated.shape == truncated.shape == (3,)
    assert rewards.dtype == np.float64 and terminated.dtype == bool


STEP_FOR_STEP_CASES = [
    *[(env_id, {}) for env_id in ENV_IDS],
    ("ArmReach-v0", {"control_mode": "joint_position"}),
    ("ArmReach-v0", {"control_mode": "ee_delta"}),
    ("ArmReach-v0", {"reward_type": "sparse", "ctrl_cost_weight": 0.1}),
    ("ArmTrack-v0", {"control_mode": "joint_position"}),
    ("ArmTrack-v0", {"reference": "task"}),
    ("ArmTrack-v0", {"reference": "task", "control_mode": "joint_position"}),
    ("ArmTrack-v0", {"reference": "task", "control_mode": "ee_delta"}),
    ("ArmImpedance-v0", {"control_mode": "joint_position"}),
    ("ArmImpedance-v0", {"control_mode": "ee_delta"}),
    ("ArmImpedance-v0", {"surface": "wall"}),
    ("ArmImpedance-v0", {"surface": None}),
    ("ArmReach-v0", {"safety_stop": True}),
    ("ArmTrack-v0", {"safety_stop": True}),
    ("ArmImpedance-v0", {"safety_stop": True}),
]


@pytest.mark.parametrize(("env_id", "kwargs"), STEP_FOR_STEP_CASES)
def test_matches_single_envs_step_for_step(env_id, kwargs):
    """Sub-env i with seed s + i plays the episode of a single env reset with s + i, through
    autoresets, bit for bit: observations, rewards, flags and every info entry (every env,
    every control mode: the position modes' servos are actuators that depend on the state)."""
    stops = check_step_for_step(env_id, 3, kwargs)
    if kwargs.get("safety_stop"):
        assert stops > 0  # safety stops among the steps compared


@pytest.mark.slow
@pytest.mark.parametrize(("n", "threads"), [(1, 1), (16, 1), (16, 2)])
@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_matches_single_envs_step_for_step_at_1_and_16_arms(env_id, n, threads):
    """As above with one arm and with 16, the physics on one thread or two."""
    check_step_for_step(env_id, n, {"num_threads": threads}, horizon=40 if n == 16 else None)


def check_step_for_step(env_id: str, n: int, kwargs: dict, horizon: int | None = None) -> int:
    """Step a vector env of n arms and n single envs alike (random actions, seeds 42 + i) and
    compare everything they return, bit for bit, through an autoreset (unless `horizon` is
    shorter than an episode). Returns how many safety stops it saw."""
    vec_kwargs = dict(kwargs)
    kwargs = {k: v for k, v in kwargs.items() if k != "num_threads"}
    vec = make_vec(env_id, n, **vec_kwargs)
    singles = [gym.make(env_id, **kwargs) for _ in range(n)]
    if horizon is None:
        horizon = gym.spec(env_id).max_episode_steps + 5  # crosses one autoreset
    rng = np.random.default_rng(0)
    vec_obs, _ = vec.reset(seed=42)
    single_obs = [env.reset(seed=42 + i)[0] for i, env in enumerate(singles)]
    autoreset = np.zeros(n, dtype=bool)
    stops = 0
    for _ in range(horizon):
        for i in range(n):
            expected = single_obs[i]
            got = {k: v[i] for k, v in vec_obs.items()} if isinstance(vec_obs, dict) else vec_obs[i]
            assert data_equivalence(got, expected, exact=True)
        actions = rng.uniform(-1, 1, size=(n, *vec.single_action_space.shape))
        vec_obs, rewards, terminated, truncated, vec_info = vec.step(actions)
        for i, env in enumerate(singles):
            if autoreset[i]:
                single_obs[i], info = env.reset()
                assert rewards[i] == 0.0 and not terminated[i] and not truncated[i]
            else:
                single_obs[i], reward, term, trunc, info = env.step(actions[i])
                assert rewards[i] == reward and terminated[i] == term and truncated[i] == trunc
            for key, value in info.items():
                assert vec_info[f"_{key}"][i], key
                assert np.array_equal(vec_info[key][i], value), key
                if np.ndim(value) == 0 and not isinstance(value, str):
                    assert vec_info[key].dtype == np.asarray(value).dtype, key
            stops += "safety_stop" in info
        autoreset = terminated | truncated
    return stops


def test_autoreset_next_step_mode():
    vec = make_vec("ArmReach-v0", 2, max_episode_steps=3)
    assert vec.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    vec.reset(seed=0)
    zeros = np.zeros((2, 7))
    for _ in range(2):
        _, _, _, truncated, _ = vec.step(zeros)
        assert not truncated.any()
    obs, _, _, truncated, _ = vec.step(zeros)
    assert truncated.all()
    obs, rewards, terminated, truncated, _ = vec.step(zeros)  # the reset step
    np.testing.assert_array_equal(rewards, 0.0)
    assert not truncated.any() and not terminated.any()
    np.testing.assert_array_equal(obs["observation"][:, 7:14], 0.0)  # at rest again


def test_infos_are_batched_with_masks():
    vec = make_vec("ArmReach-v0", 2)
    vec.reset(seed=0)
    _, _, _, _, info = vec.step(np.zeros((2, 7)))
    assert info["distance"].shape == (2,) and info["_distance"].all()
    assert info["is_success"].dtype == bool


def test_seeding_and_fresh_observations():
    a = make_vec("ArmReach-v0", 2)
    b = make_vec("ArmReach-v0", 2)
    obs_a, _ = a.reset(seed=5)
    obs_b, _ = b.reset(seed=5)
    assert data_equivalence(obs_a, obs_b, exact=True)
    assert not np.array_equal(obs_a["desired_goal"][0], obs_a["desired_goal"][1])
    kept = {k: v.copy() for k, v in obs_a.items()}
    a.step(np.zeros((2, 7)))
    assert data_equivalence(obs_a, kept, exact=True)


@pytest.mark.parametrize(
    ("actions", "message"),
    [
        (np.zeros((3, 7)), r"actions must have shape \(2, 7\), got \(3, 7\)"),
        (np.array([[0.0] * 7, [np.nan] * 7]), r"actions must be finite; rows \[1\]"),
    ],
)
def test_bad_actions(actions, message):
    vec = make_vec("ArmReach-v0", 2)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        vec.step(actions)


def test_bad_num_envs():
    with pytest.raises(ValueError, match="num_envs must be a positive int"):
        make_vec("ArmReach-v0", 0)


def test_env_kwargs_reach_every_sub_env():
    vec = make_vec("ArmReach-v0", 2, control_mode="ee_delta")
    assert vec.single_action_space.shape == (3,)
    assert all(env.control_mode == "ee_delta" for env in vec.envs)


def test_a_diverging_arm_is_truncated_like_a_single_env():
    """MuJoCo resets a diverging arm mid-rollout, and the batch stops it at the warning; the
    vector env steps that arm again on its own data so that it ends exactly as a single env does
    (truncated, info["diverged"]), the others go on."""
    vec = make_vec("ArmReach-v0", 3)
    single = gym.make("ArmReach-v0").unwrapped
    vec.reset(seed=0)
    single.reset(seed=1)
    rng = np.random.default_rng(3)
    for _ in range(3):  # batched steps first: the arm's data must hold the last one's state
        actions = rng.uniform(-1, 1, size=(3, 7))
        vec.step(actions)
        single.step(actions[1])
    for env in (vec.envs[1], single):
        env.set_state(env.data.qpos, np.full(7, 1e12))  # beyond MuJoCo's bounds on purpose
    obs, rewards, terminated, truncated, info = vec.step(np.zeros((3, 7)))
    expected_obs, expected_reward, _, expected_truncated, expected_info = single.step(np.zeros(7))
    assert truncated.tolist() == [False, True, False] and not terminated.any()
    assert info["diverged"][1] and info["_diverged"].tolist() == [False, True, False]
    assert info["divergence"][1] == expected_info["divergence"]
    assert rewards[1] == expected_reward and expected_truncated
    got = {key: value[1] for key, value in obs.items()}
    assert data_equivalence(got, expected_obs, exact=True)
    obs, rewards, _, truncated, info = vec.step(np.zeros((3, 7)))  # the autoreset step
    assert rewards[1] == 0.0 and not truncated.any()
    assert np.all(np.isfinite(obs["observation"]))


@pytest.mark.parametrize("kwargs", [{}, {"control_mode": "ee_delta"}])
def test_matches_single_envs_through_masked_resets_and_extreme_actions(kwargs):
    """The batched physics (each arm's state and inputs read from its data into the batch, its
    final state set back) through short episodes, a reset of some arms by `reset_mask`, and
    bang-bang actions beyond [-1, 1]."""
    n, length = 3, 17
    vec = make_vec("ArmReach-v0", n, max_episode_steps=length, **kwargs)
    singles = [gym.make("ArmReach-v0", max_episode_steps=length, **kwargs) for _ in range(n)]
    rng = np.random.default_rng(7)
    vec_obs, _ = vec.reset(seed=3)
    single_obs = [env.reset(seed=3 + i)[0] for i, env in enumerate(singles)]
    autoreset = np.zeros(n, dtype=bool)
    shape = (n, *vec.single_action_space.shape)
    for t in range(80):
        if t == 40:
            mask = np.array([True, False, True])
            vec_obs, _ = vec.reset(seed=100, options={"reset_mask": mask})
            for i in (0, 2):
                single_obs[i], _ = singles[i].reset(seed=100 + i)
                autoreset[i] = False
        if t % 5 == 0:
            actions = rng.choice([-3.0, 3.0], size=shape)
        else:
            actions = rng.uniform(-1, 1, size=shape)
        vec_obs, rewards, terminated, truncated, _ = vec.step(actions)
        for i, env in enumerate(singles):
            if autoreset[i]:
                single_obs[i], _ = env.reset()
            else:
                single_obs[i], reward, term, trunc, _ = env.step(actions[i])
                assert (rewards[i], terminated[i], truncated[i]) == (reward, term, trunc)
            got = {key: value[i] for key, value in vec_obs.items()}
            assert data_equivalence(got, single_obs[i], exact=True)
        autoreset = terminated | truncated


def test_sub_envs_changed_between_steps_match_single_envs_changed_alike():
    """The batch starts every step from the state and inputs each arm's data holds, and sets
    its final state back there. Changes made through `call` or `envs` (set_state, an applied
    force written into the data) reach the physics as in a single env, and the data of a sub-env
    (its ctrl included) reads as a single env's, through autoresets."""
    n, length = 3, 25
    vec = make_vec("ArmReach-v0", n, max_episode_steps=length)
    singles = [gym.make("ArmReach-v0").unwrapped for _ in range(n)]
    vec.reset(seed=11)
    for i, env in enumerate(singles):
        env.reset(seed=11 + i)
    rng = np.random.default_rng(5)
    autoreset = np.zeros(n, dtype=bool)
    for t in range(70):
        if t == 10:  # through call: every sub-env
            qpos, qvel = rng.uniform(-0.5, 0.5, size=7), rng.uniform(-1, 1, size=7)
            vec.call("set_state", qpos, qvel)
            for env in singles:
                env.set_state(qpos, qvel)
        if t == 20:  # through envs: one sub-env
            qpos, qvel = rng.uniform(-0.5, 0.5, size=7), rng.uniform(-1, 1, size=7)
            vec.envs[1].set_state(qpos, qvel)
            singles[1].set_state(qpos, qvel)
        if t == 30:  # an applied force written into the data: it acts on every later step
            force = np.array([0.0, 0.0, 80.0, 0.0, 5.0, 0.0])
            vec.envs[2].data.xfrc_applied[3] = force
            singles[2].data.xfrc_applied[3] = force
        if t in (15, 26, 27, 45):  # after batched steps, and around an autoreset (t = 25)
            for env, single in zip(vec.envs, singles, strict=True):
                np.testing.assert_array_equal(env.data.ctrl, single.data.ctrl)
                np.testing.assert_array_equal(env.data.qpos, single.data.qpos)
                np.testing.assert_array_equal(env.data.qvel, single.data.qvel)
        actions = rng.uniform(-1, 1, size=(n, 7))
        obs, rewards, terminated, truncated, _ = vec.step(actions)
        for i, env in enumerate(singles):
            if autoreset[i]:
                expected = env.reset()[0]
            else:
                expected, reward, term, _, _ = env.step(actions[i])
                assert (rewards[i], terminated[i]) == (reward, term)
            got = {key: value[i] for key, value in obs.items()}
            assert data_equivalence(got, expected, exact=True), (t, i)
        autoreset = terminated | truncated


@pytest.mark.parametrize("env_id", ["ArmTrack-v0", "ArmImpedance-v0"])
def test_a_model_changed_through_envs_acts_from_the_first_substep(env_id):
    """A change of a sub-env's model made through `envs` (with `set_state` after it, as
    `ArmEnv.set_state` asks) acts as on a single env changed alike, also for an arm stepping
    while the other resets."""
    n, length = 2, 10
    vec = make_vec(env_id, n, max_episode_steps=length)
    singles = [gym.make(env_id).unwrapped for _ in range(n)]
    obs, _ = vec.reset(seed=3)
    for i, env in enumerate(singles):
        env.reset(seed=3 + i)
    rng = np.random.default_rng(1)
    autoreset = np.zeros(n, dtype=bool)
    for t in range(16):
        if t == 3:  # arm 1's episode restarts: arm 0's ends first, then arm 1 steps alone
            obs, _ = vec.reset(options={"reset_mask": np.array([False, True])})
            singles[1].reset()
        if t in (5, 10):  # at t = 10 arm 0 resets and arm 1 steps alone, on its own data
            for env in (vec.envs[1], singles[1]):
                env.model.dof_damping[:] += 5.0
                env.set_state(env.data.qpos.copy(), env.data.qvel.copy())
        actions = rng.uniform(-0.5, 0.5, size=(n, 7))
        obs, _, terminated, truncated, _ = vec.step(actions)
        for i, env in enumerate(singles):
            expected = env.reset()[0] if autoreset[i] else env.step(actions[i])[0]
            np.testing.assert_array_equal(obs[i], expected, err_msg=f"t={t}, arm {i}")
        autoreset = terminated | truncated
    assert autoreset.tolist() == [False, False]  # both arms went through an autoreset


def test_a_sub_env_model_changed_through_envs_is_scored_with_its_own_kinematics():
    """A link moved in one sub-env's model (through `envs`) is scored with that model, as
    single envs changed alike (`set_state` after the change, as `ArmEnv.set_state` asks)."""
    n = 3
    vec, singles = vec_and_singles("ArmReach-v0", n, seed=4)
    rng = np.random.default_rng(9)
    for t in range(12):
        if t == 5:  # a model change, then set_state so that it acts from the next substep
            for env in (vec.envs[1], singles[1]):
                env.model.body_pos[env.model.body("link4").id] += [0.0, 0.0, 0.05]
                env.set_state(env.data.qpos.copy(), env.data.qvel.copy())
        actions = rng.uniform(-1, 1, size=(n, 7))
        obs, rewards, _, _, _ = vec.step(actions)
        for i, env in enumerate(singles):
            expected, reward, _, _, _ = env.step(actions[i])
            assert rewards[i] == reward, (t, i)
            got = {key: value[i] for key, value in obs.items()}
            assert data_equivalence(got, expected, exact=True), (t, i)


def test_set_state_through_call_reaches_the_physics():
    """`set_state` through `call` acts as on single envs changed alike."""
    n = 2
    vec, singles = vec_and_singles("ArmTrack-v0", n, seed=6)
    rng = np.random.default_rng(4)
    for t in range(8):
        if t == 3:
            qpos, qvel = rng.uniform(-0.5, 0.5, size=7), rng.uniform(-1, 1, size=7)
            vec.call("set_state", qpos, qvel)
            for env in singles:
                env.set_state(qpos, qvel)
        actions = rng.uniform(-0.3, 0.3, size=(n, 7))
        obs, rewards, _, _, _ = vec.step(actions)
        for i, env in enumerate(singles):
            expected, reward, _, _, _ = env.step(actions[i])
            assert rewards[i] == reward, (t, i)
            np.testing.assert_array_equal(obs[i], expected)


@pytest.mark.parametrize(("n", "threads"), [(2, 1), (16, 2)])
def test_a_divergence_in_an_episodes_first_substep_is_reported_as_by_a_single_env(
    n, threads, monkeypatch
):
    """MuJoCo resets a diverging arm to t = 0 and steps on, so a divergence in the first
    substep of an episode ends at the clock of a good step; the batch stops that arm at its
    warning, and it steps again on its own data, where its env sees MuJoCo's warning."""
    vec = make_vec("ArmReach-v0", n, num_threads=threads)
    single = gym.make("ArmReach-v0").unwrapped
    vec.reset(seed=0)
    single.reset(seed=0)
    own = count_own_physics(vec, monkeypatch)
    for env in (vec.envs[0], single):
        env.set_state(env.data.qpos.copy(), np.full(7, 1e11))  # beyond mjMAXVAL
    obs, _, _, truncated, info = vec.step(np.zeros((n, 7)))
    expected, _, _, single_truncated, single_info = single.step(np.zeros(7))
    assert truncated[0] and single_truncated
    assert info["divergence"][0] == single_info["divergence"]
    assert data_equivalence({k: v[0] for k, v in obs.items()}, expected, exact=True)
    assert not truncated[1:].any()
    assert own == [1] + [0] * (n - 1)


def test_inputs_written_into_a_sub_envs_data_reach_its_physics():
    """All of MuJoCo's user inputs written into a sub-env's data through `envs` (here joint
    forces, `qfrc_applied`) act as in a single env."""
    vec, singles = vec_and_singles("ArmReach-v0", 2, seed=8)
    for env in (vec.envs[0], singles[0]):
        env.data.qfrc_applied[:] = 5.0
    for _ in range(3):
        obs, _, _, _, _ = vec.step(np.zeros((2, 7)))
        for i, env in enumerate(singles):
            expected = env.step(np.zeros(7))[0]
            assert data_equivalence({k: v[i] for k, v in obs.items()}, expected, exact=True)


def test_sub_envs_data_are_current_after_a_hand_over_and_after_close():
    """Handed over (`envs`), a sub-env's data hold its last state and what mj_step1 computes
    there (not only its kinematics), as a single env's do; so after `close()`."""
    vec = make_vec("ArmReach-v0", 2)
    single = gym.make("ArmReach-v0").unwrapped
    vec.reset(seed=5)
    single.reset(seed=5)
    rng = np.random.default_rng(0)
    for _ in range(4):
        actions = rng.uniform(-1, 1, size=(2, 7))
        vec.step(actions)
        single.step(actions[0])
    data = vec.envs[0].data
    for field in ("qpos", "qvel", "site_xpos", "subtree_com", "cvel", "cdof"):
        np.testing.assert_array_equal(getattr(data, field), getattr(single.data, field), field)
    actions = rng.uniform(-1, 1, size=(2, 7))
    obs = vec.step(actions)[0]
    vec.close()
    np.testing.assert_array_equal(vec.envs[0].data.qpos, obs["observation"][0, :7])


def count_own_physics(vec: ArmVectorEnv, monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Count, per sub-env, the env steps whose physics ran on the sub-env's own data (plain
    `mj_step`s on it, `arm_envs.physics.StepPhysics`' fallback) rather than in the vector env's
    batch: a live list."""
    counts = [0] * vec.num_envs
    datas = {id(env.data): i for i, env in enumerate(vec.envs)}
    frame_skip = vec.envs[0].frame_skip
    substeps = [0] * vec.num_envs
    step = mujoco.mj_step

    def counted(model: mujoco.MjModel, data: mujoco.MjData, *args: object) -> None:
        arm = datas.get(id(data))
        if arm is not None:
            substeps[arm] += 1
            counts[arm] = substeps[arm] // frame_skip
        step(model, data, *args)

    monkeypatch.setattr(mujoco, "mj_step", counted)
    return counts


@pytest.mark.slow
@pytest.mark.parametrize("threads", [1, 2])
def test_a_diverging_arm_among_16_steps_again_on_its_own_data(threads, monkeypatch):
    """16 arms on one or two threads: the usual steps run every arm in the batch (none on its
    own data); the step in which one arm diverges (MuJoCo resets it in the batch, whose warning
    counters rise) runs that arm again on its own data, and it ends as a single env does,
    while the other 15 go on bit for bit."""
    n, diverging_arm = 16, 11
    vec, singles = vec_and_singles("ArmTrack-v0", n, seed=20, num_threads=threads)
    own = count_own_physics(vec, monkeypatch)
    rng = np.random.default_rng(8)
    for t in range(8):
        if t == 5:
            for env in (vec.envs[diverging_arm], singles[diverging_arm]):
                env.set_state(env.data.qpos.copy(), np.full(7, 1e12))
        actions = rng.uniform(-1, 1, size=(n, 7))
        obs, rewards, terminated, truncated, info = vec.step(actions)
        for i, env in enumerate(singles):
            if t == 6 and i == diverging_arm:  # the autoreset step after the divergence
                expected, reward, term, trunc, expected_info = env.reset()[0], 0.0, False, False, {}
            else:
                expected, reward, term, trunc, expected_info = env.step(actions[i])
            np.testing.assert_array_equal(obs[i], expected, err_msg=f"t={t}, arm {i}")
            assert (rewards[i], terminated[i], truncated[i]) == (reward, term, trunc), (t, i)
            for key, value in expected_info.items():
                assert np.array_equal(info[key][i], value), (t, i, key)
        if t < 5:
            assert own == [0] * n
        if t == 5:
            assert info["_diverged"].tolist() == [i == diverging_arm for i in range(n)]
            assert truncated.tolist() == [i == diverging_arm for i in range(n)]
    assert own == [1 if i == diverging_arm else 0 for i in range(n)]


def test_the_batch_records_what_the_envs_own_physics_records(monkeypatch):
    """An arm's records from the batch (state, actuator forces, sensor readings at every
    substep) are the very numbers its env's own physics records: the batch's final state is
    the arm's data's, and impedance's contact forces at every substep are the single env's,
    bit for bit, while a stiff controller presses on the table."""
    n = 2
    vec, singles = vec_and_singles("ArmImpedance-v0", n, seed=2, num_pulses=0)
    own = count_own_physics(vec, monkeypatch)
    largest = 0.0
    for _ in range(150):
        actions = np.stack([stiff_press(env) for env in singles])
        _, _, _, _, info = vec.step(actions)
        for i, env in enumerate(singles):
            expected = env.step(actions[i])[4]
            np.testing.assert_array_equal(
                info["contact_force_substeps"][i], expected["contact_force_substeps"]
            )
            largest = max(largest, expected["contact_force_peak"])
        time = vec.physics.bind("time")
        assert [env.data.time for env in vec.envs] == time.tolist()
    assert largest > 100.0 and own == [0, 0]


def stiff_press(env) -> np.ndarray:
    """A stiff Cartesian impedance (4000 N/m) towards the env's reference, which presses into
    the table: torques over the limits."""
    layout = env.observation_layout
    obs = env.last_observation
    q, dq = obs[layout["q"]], obs[layout["dq"]]
    arm = env.arm
    position, _, jacobian = arm.fk_jacobian(q)
    force = 4000.0 * (obs[layout["ee_pos_ref"]] - position) + 200.0 * (
        obs[layout["ee_vel_ref"]] - jacobian[:3] @ dq
    )
    torque = jacobian[:3].T @ force + arm.gravity(q) - 2.0 * dq
    return np.clip(torque / arm.torque_limits, -1.0, 1.0)


def test_changes_through_set_attr_call_and_get_attr_act_as_on_single_envs():
    """Between steps: `set_attr` turns the safety stop on, a model edited through `get_attr`
    and joint limits narrowed in place through `envs` are judged from the next step on, as on
    single envs changed alike."""
    n = 3
    vec, singles = vec_and_singles("ArmReach-v0", n, seed=30)
    rng = np.random.default_rng(12)
    stops = 0
    env_needs_reset = np.zeros(n, dtype=bool)
    for t in range(40):
        if t == 4:
            vec.set_attr("safety_stop", True)
            for env in singles:
                env.safety_stop = True
        if t == 8:
            for model in (*vec.get_attr("model"), *(env.model for env in singles)):
                model.dof_damping[:] += 3.0
        if t == 12:
            for env in (vec.envs[2], singles[2]):
                env.arm.joint_limits[:] *= 0.5  # in place: the arrays the limits are judged by
        actions = rng.uniform(-1, 1, size=(n, 7))
        obs, rewards, terminated, truncated, info = vec.step(actions)
        for i, env in enumerate(singles):
            if env_needs_reset[i]:
                expected, expected_info = env.reset()
                reward, term, trunc = 0.0, False, False
            else:
                expected, reward, term, trunc, expected_info = env.step(actions[i])
            assert data_equivalence({k: v[i] for k, v in obs.items()}, expected, exact=True)
            assert (rewards[i], terminated[i], truncated[i]) == (reward, term, trunc), (t, i)
            for key, value in expected_info.items():
                assert np.array_equal(info[key][i], value), (t, i, key)
            stops += "safety_stop" in expected_info
        env_needs_reset = terminated | truncated
    assert stops > 3


def test_num_threads():
    """The physics threads: one per 8 arms by default (at least one, at most one per CPU and
    per arm), or as asked; anything else is refused naming the argument."""
    assert make_vec("ArmReach-v0", 1).num_threads == 1
    assert make_vec("ArmReach-v0", 16).num_threads == min(2, os.cpu_count() or 1)
    vec = make_vec("ArmReach-v0", 3, num_threads=2)
    assert vec.num_threads == 2 == vec.physics.nthread
    assert make_vec("ArmReach-v0", 2, num_threads=8).num_threads == 2
    for bad in (0, 1.5, True, "2"):
        with pytest.raises(ValueError, match="num_threads must be an int in"):
            make_vec("ArmReach-v0", 2, num_threads=bad)


def test_a_sub_env_kept_across_steps_stays_current_and_its_writes_act():
    """A reference to a sub-env kept from before the steps reads its current data, and a
    `set_state` through it acts from the next step, as on a single env changed alike (the
    arms' states live in the batch between steps: reading a sub-env brings them up to date)."""
    vec, singles = vec_and_singles("ArmReach-v0", 2, seed=3)
    kept = vec.envs
    rng = np.random.default_rng(1)
    for _ in range(3):
        actions = rng.uniform(-1, 1, size=(2, 7))
        vec.step(actions)
        for i, env in enumerate(singles):
            env.step(actions[i])
    np.testing.assert_array_equal(kept[0].data.qpos, singles[0].data.qpos)
    np.testing.assert_array_equal(kept[1].data.site_xpos, singles[1].data.site_xpos)
    for env in (kept[0], singles[0]):
        env.set_state(np.full(7, 0.3), np.zeros(7))
    obs = vec.step(np.zeros((2, 7)))[0]
    expected = singles[0].step(np.zeros(7))[0]
    np.testing.assert_array_equal(obs["observation"][0], expected["observation"])
    np.testing.assert_array_equal(
        kept[0].data.qfrc_actuator, singles[0].data.qfrc_actuator
    )  # (the actuation at the final state is current in the data too)


def test_steps_before_a_reset_and_copies_are_refused():
    """Stepping arms never reset is refused (as a single env refuses it); an ArmVectorEnv,
    whose states live in its batch, refuses to be pickled or copied, naming what can be."""
    import copy
    import pickle

    vec = make_vec("ArmReach-v0", 2)
    with pytest.raises(gym.error.ResetNeeded, match=r"sub-env\(s\) \[0, 1\] were never reset"):
        vec.step(np.zeros((2, 7)))
    vec.reset(seed=0, options={"reset_mask": np.array([True, False])})
    with pytest.raises(gym.error.ResetNeeded, match=r"\[1\] were never reset"):
        vec.step(np.zeros((2, 7)))
    with pytest.raises(ValueError, match=r"reset_mask'\] must be a bool array of shape \(2,\)"):
        vec.reset(options={"reset_mask": [0, 5]})
    with pytest.raises(TypeError, match="options must be a dict or None, got str"):
        vec.reset(options="x")
    with pytest.raises(TypeError, match="seed must be an int, a list of 2 ints"):
        vec.reset(seed=1.5)
    with pytest.raises(ValueError, match="actions must be a regular array of numbers"):
        vec.reset(seed=0)
        vec.step([[0.0] * 7, [0.0] * 6])
    for copier in (copy.deepcopy, lambda v: pickle.loads(pickle.dumps(v))):
        with pytest.raises(TypeError, match=r"cannot be pickled or copied.*copy its sub-envs"):
            copier(vec)


def test_each_arm_follows_its_own_time_limit_setting_and_call_reset_restarts_it():
    """`follows_time_limit` set on one sub-env acts on that arm only (its task's truncation is
    a row of the shared episode rows), and `call("reset")` starts the vector env's own episode
    count anew, as SyncVectorEnv does."""
    vec = make_vec("ArmTrack-v0", 2, max_episode_steps=200)
    vec.reset(seed=0)
    vec.envs[1].follows_time_limit = False  # (arm 1: the task's own end, 125 steps)
    ends = {}
    for t in range(130):
        truncated = vec.step(np.zeros((2, 7)))[3]
        for i in np.flatnonzero(truncated):
            ends.setdefault(int(i), t + 1)
    assert ends == {1: 125}
    vec = make_vec("ArmReach-v0", 1, max_episode_steps=5)
    vec.reset(seed=0)
    for _ in range(3):
        vec.step(np.zeros((1, 7)))
    vec.call("reset")
    steps = 0
    while not vec.step(np.zeros((1, 7)))[3][0]:
        steps += 1
    assert steps + 1 == 5
