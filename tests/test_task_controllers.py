"""The classical solutions of ArmTrack-v0 and ArmImpedance-v0 meet their measured thresholds.

Measured with `python -m baselines.evaluate --episodes 50 --seed 0` (see the README); these tests
run 5 other episodes each and leave a margin.
"""

import gymnasium as gym
import numpy as np
import pytest

import arm_envs  # noqa: F401
from baselines import make_policy
from baselines.evaluate import episode_metrics, run_episode


def metrics_of(env_id: str, policy_name: str, episodes: int = 5, **env_kwargs) -> dict[str, float]:
    env = gym.make(env_id, **env_kwargs)
    policy = make_policy(policy_name, env)
    base = env.unwrapped
    tolerance = float(getattr(base.task, "return_tolerance", 0.03))
    per_episode = [
        episode_metrics(
            run_episode(env, policy, seed=500 + i, record=False),
            base.dt,
            base.arm.torque_limits,
            tolerance,
        )
        for i in range(episodes)
    ]
    return {key: float(np.mean([m[key] for m in per_episode])) for key in per_episode[0]}


def test_joint_trajectory_tracks_and_computed_torque_does_better():
    pd = metrics_of("ArmTrack-v0", "joint_trajectory", reference="joint")
    ct = metrics_of("ArmTrack-v0", "computed_torque", reference="joint")
    assert pd["joint_error_rms"] < 0.05  # measured 0.028 rad
    assert ct["joint_error_rms"] < 0.005  # measured 0.0016 rad
    assert ct["joint_error_rms"] < 0.2 * pd["joint_error_rms"]
    assert pd["success"] == 1.0 and ct["success"] == 1.0


@pytest.mark.parametrize(
    ("name", "rms_below"),
    [("resolved_rate", 0.003), ("resolved_rate_nullspace", 0.015), ("osc", 0.01)],
)
def test_task_space_tracking(name, rms_below):
    result = metrics_of("ArmTrack-v0", name, reference="task")
    assert result["ee_error_rms"] < rms_below  # measured 0.0008 / 0.0036 / 0.0030 m
    assert result["success"] >= 0.8


@pytest.mark.parametrize("name", ["impedance", "osc"])
def test_task_space_control_keeps_contact_force_under_the_limit(name):
    result = metrics_of("ArmImpedance-v0", name)
    # measured over seeds 0..19: impedance 18.7 N max (16.1 mean), osc 19.5 N (15.0), both
    # 100 % success; limit 30 N, judged at every physics substep
    assert result["peak_contact_force"] < 25.0
    assert result["success"] >= 0.8
    assert result["settle_time"] < 0.5


def test_stiff_control_exceeds_the_contact_force_limit():
    stiff = metrics_of("ArmImpedance-v0", "stiff_joint")
    limit = gym.make("ArmImpedance-v0").unwrapped.task.force_limit
    assert stiff["peak_contact_force"] > 5 * limit  # measured ~300 N
    assert stiff["success"] == 0.0


@pytest.mark.parametrize(
    ("env_id", "kwargs", "name", "message"),
    [
        ("ArmTrack-v0", {"reference": "task"}, "joint_trajectory", "needs q_ref or a goal"),
        ("ArmTrack-v0", {"reference": "joint"}, "impedance", "needs ee_pos_ref or a goal"),
        ("ArmImpedance-v0", {}, "ik", "needs a goal-conditioned target"),
    ],
)
def test_controller_that_does_not_fit_the_env_says_so(env_id, kwargs, name, message):
    with pytest.raises(ValueError, match=message):
        make_policy(name, gym.make(env_id, **kwargs))


def test_settle_time_metric():
    from baselines.evaluate import settle_times

    infos = [
        {"external_force": f, "position_error": e}
        for f, e in [(0, 0.0), (30, 0.01), (30, 0.05), (0, 0.06), (0, 0.04), (0, 0.02), (0, 0.01)]
    ]
    assert settle_times(infos, dt=0.02, tolerance=0.03) == [pytest.approx(0.04)]


# ------------------------------------------------------------------ impedance damping from Lambda
def configurations(arm, count: int = 6) -> np.ndarray:
    """Configurations across the workspace, away from the joint limits and singularities."""
    rng = np.random.default_rng(11)
    q = rng.uniform(0.8 * arm.joint_limits[:, 0], 0.8 * arm.joint_limits[:, 1], (count, arm.n))
    q[:, 3] = np.clip(q[:, 3], None, -0.4)  # the elbow bent
    q[:, 5] = np.where(np.abs(q[:, 5]) < 0.4, 0.4, q[:, 5])  # the wrist bent
    return q


def modal_damping_ratios(inertia, damping, stiffness) -> np.ndarray:
    """zeta_i = u_i^T D u_i / (2 omega_i u_i^T Lambda u_i) over the modes K u = omega^2 Lambda u
    of the undamped closed loop Lambda x'' + D x' + K x = 0 (exact where D keeps the modes)."""
    factor = np.linalg.inv(np.linalg.cholesky(inertia))
    omega2, vectors = np.linalg.eigh(factor @ stiffness @ factor.T)
    modes = factor.T @ vectors
    return np.array(
        [
            (u @ damping @ u) / (2.0 * np.sqrt(w) * (u @ inertia @ u))
            for w, u in zip(omega2, modes.T, strict=True)
        ]
    )


def damping_at(policy, q):
    arm = policy.arm_rows(q, np.zeros(q.shape))
    damping, inertia = policy.damping_matrices(arm)
    return arm, damping, inertia


@pytest.mark.parametrize("ratio", [1.0, 0.6])
def test_impedance_damping_gives_the_damping_ratio_in_every_direction(ratio):
    env = gym.make("ArmImpedance-v0")
    k = 300.0  # isotropic: K commutes with Lambda, so every mode is damped with ratio zeta
    policy = make_policy("impedance", env, stiffness=k, rotational_stiffness=k, damping_ratio=ratio)
    q = configurations(policy.arm)
    arm, damping, inertia = damping_at(policy, q)
    for i in range(len(q)):
        inverse = arm.jacobian_minv[i] @ arm.jacobian[i].T
        np.testing.assert_allclose(inertia[i] @ inverse, np.eye(6), atol=1e-8)
        values, vectors = np.linalg.eigh(inertia[i])
        root = vectors @ np.diag(np.sqrt(values)) @ vectors.T
        np.testing.assert_allclose(damping[i], 2 * ratio * np.sqrt(k) * root, rtol=1e-9)
        np.testing.assert_allclose(damping[i], damping[i].T, rtol=0, atol=1e-9)
        # along each eigendirection of Lambda (mass mu): d = 2 zeta sqrt(k mu), the 1-D law
        for mu, u in zip(values, vectors.T, strict=True):
            assert u @ damping[i] @ u == pytest.approx(2 * ratio * np.sqrt(k * mu), rel=1e-9)
        stiffness = k * np.eye(6)
        ratios = modal_damping_ratios(inertia[i], damping[i], stiffness)
        np.testing.assert_allclose(ratios, ratio, rtol=1e-8)
        # ... and the closed loop's poles: s = omega (-zeta +- i sqrt(1 - zeta^2))
        if ratio < 1.0:
            lam_inv = np.linalg.inv(inertia[i])
            state = np.block(
                [[np.zeros((6, 6)), np.eye(6)], [-lam_inv @ stiffness, -lam_inv @ damping[i]]]
            )
            poles = np.linalg.eigvals(state)
            np.testing.assert_allclose(-poles.real / np.abs(poles), ratio, rtol=1e-6)


def test_impedance_damping_with_the_configured_anisotropic_stiffness():
    """K = diag(400 N/m, 50 N m/rad) does not commute with Lambda: D stays symmetric positive
    definite and the modal damping ratios stay near zeta (measured 0.95-1.0 over the envs'
    workspaces, against 0.05-1.5 for the former fixed damping)."""
    env = gym.make("ArmImpedance-v0")
    policy = make_policy("impedance", env)
    assert policy.damping is None and policy.damping_ratio == 1.0
    q = configurations(policy.arm)
    _, damping, inertia = damping_at(policy, q)
    stiffness = policy.stiffness_matrix
    for i in range(len(q)):
        np.testing.assert_allclose(damping[i], damping[i].T, rtol=0, atol=1e-9)
        assert np.linalg.eigvalsh(damping[i]).min() > 0
        ratios = modal_damping_ratios(inertia[i], damping[i], stiffness)
        assert ratios.min() > 0.9 and ratios.max() < 1.0 + 1e-9, ratios


def test_impedance_position_only_is_critically_damped_exactly():
    env = gym.make("ArmReach-v0")
    policy = make_policy("impedance", env)  # configs: orientation free on ArmReach-v0
    assert policy.task_dims == 3
    q = configurations(policy.arm)
    _, damping, inertia = damping_at(policy, q)
    for i in range(len(q)):
        ratios = modal_damping_ratios(inertia[i], damping[i], 400.0 * np.eye(3))
        np.testing.assert_allclose(ratios, 1.0, rtol=1e-8)


def test_impedance_fixed_damping_is_an_option():
    env = gym.make("ArmImpedance-v0")
    policy = make_policy("impedance", env, damping=80.0, rotational_damping=[4.0, 5.0, 6.0])
    q = configurations(policy.arm, 2)
    _, damping, _ = damping_at(policy, q)
    np.testing.assert_array_equal(damping[1], np.diag([80.0, 80.0, 80.0, 4.0, 5.0, 6.0]))
    with pytest.raises(ValueError, match="'rotational_damping' must be given with 'damping'"):
        make_policy("impedance", env, damping=80.0)
    with pytest.raises(ValueError, match="'rotational_damping' needs 'damping'"):
        make_policy("impedance", env, rotational_damping=5.0)
    with pytest.raises(ValueError, match="'damping_ratio' must be a positive number"):
        make_policy("impedance", env, damping_ratio=0.0)


# ------------------------------------------------------------------ orientation
@pytest.mark.parametrize("name", ["impedance", "osc"])
def test_the_tool_axis_is_aligned_with_the_surface_normal(name):
    env = gym.make("ArmImpedance-v0")
    policy = make_policy(name, env)
    normal = env.unwrapped.task.surface.normal
    assert policy.orientation_mode == "surface" and policy.task_dims == 6
    tilts = []
    for seed in range(3):
        observation, _ = env.reset(seed=seed)
        policy.predict(observation)
        start = policy.arm.fk(policy.controller_state.q_start[0])[1]
        target = policy.controller_state.rotation_target[0]
        np.testing.assert_allclose(target[:, 2], normal, atol=1e-12)  # z_ee = normal
        np.testing.assert_allclose(target @ target.T, np.eye(3), atol=1e-12)
        # the smallest such rotation: about an axis normal to both the start's z and n
        turn = target @ start.T
        axis = np.array([turn[2, 1] - turn[1, 2], turn[0, 2] - turn[2, 0], turn[1, 0] - turn[0, 1]])
        assert abs(axis @ start[:, 2]) < 1e-9 and abs(axis @ normal) < 1e-9
        for _ in range(env.unwrapped.task.episode_steps):
            action, _ = policy.predict(observation)
            observation, _, terminated, truncated, info = env.step(action)
            assert np.isfinite(action).all()
            if info["contact_force"] > 0:
                tilts.append(info["tool_tilt"])
            if terminated or truncated:
                break
        assert not info.get("diverged", False)
    assert tilts and max(tilts) < np.radians(2.0)  # measured under 1 degree


@pytest.mark.parametrize("name", ["impedance", "osc"])
def test_elsewhere_the_start_orientation_is_held(name):
    env = gym.make("ArmTrack-v0", reference="task")
    policy = make_policy(name, env, orientation="auto")
    assert policy.orientation_mode == "hold"
    observation, _ = env.reset(seed=2)
    policy.predict(observation)
    start = policy.arm.fk(policy.controller_state.q_start[0])[1]
    np.testing.assert_array_equal(policy.controller_state.rotation_target[0], start)
    for _ in range(30):
        action, _ = policy.predict(observation)
        observation, *_ = env.step(action)
    _, rotation = policy.arm.fk(env.unwrapped.data.qpos)
    angle = np.arccos(np.clip((np.trace(rotation @ start.T) - 1) / 2, -1, 1))
    assert angle < 0.05  # rad


def test_aligned_rotations_handles_the_opposite_axis():
    from baselines.classical.task_space import aligned_rotations

    start = np.diag([1.0, -1.0, -1.0])[np.newaxis]  # z = -e_z
    turned = aligned_rotations(start, np.array([0.0, 0.0, 1.0]))[0]
    np.testing.assert_allclose(turned[:, 2], [0.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(turned @ turned.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(aligned_rotations(start, start[0, :, 2])[0], start[0], atol=1e-12)


@pytest.mark.parametrize(
    ("env_id", "gains", "message"),
    [
        ("ArmReach-v0", {"orientation": "sideways"}, r"'orientation' must be one of \['auto'"),
        ("ArmReach-v0", {"orientation": "surface"}, "orientation='surface' needs a task with a"),
        ("ArmImpedance-v0", {"approach_speed": -0.1}, "'approach_speed' must be a positive"),
        ("ArmImpedance-v0", {"singularity_floor": 0.0}, "'singularity_floor' must be a positive"),
    ],
)
def test_bad_task_space_options(env_id, gains, message):
    for name in ("impedance", "osc"):
        with pytest.raises(ValueError, match=message):
            make_policy(name, gym.make(env_id), **gains)
