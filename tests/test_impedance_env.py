"""ArmImpedance-v0: checkers, surfaces, force pulses, measured contact force, success, options."""

import copy
import itertools
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import arm_envs  # noqa: F401  (registers the ids)
from arm_envs.env import WALL_CAMERA_CONFIG, ArmImpedanceEnv
from arm_envs.tasks.impedance import CLEARANCE, FREE_MARGIN, STANDOFF

MODES = ["torque", "joint_position", "ee_delta"]
START = np.array([0.05, 0.5, 0.0, -1.5, 0.0, 1.14, 0.0])
#: A compliant impedance (stiffness N/m, damping N s/m) that stays under the 30 N limit.
SOFT = (300.0, 60.0)


def make(**kwargs) -> gym.Env:
    return gym.make("ArmImpedance-v0", **kwargs)


def impedance(env: gym.Env, obs: np.ndarray, stiffness: float, damping: float) -> np.ndarray:
    """Cartesian impedance with gravity compensation, tau = J^T (K e + D de) + g - d dq."""
    layout = env.unwrapped.observation_layout
    arm = env.unwrapped.arm
    q, dq = obs[layout["q"]], obs[layout["dq"]]
    position, _, jacobian = arm.fk_jacobian(q)
    jacobian = jacobian[:3]
    force = stiffness * (obs[layout["ee_pos_ref"]] - position)
    force += damping * (obs[layout["ee_vel_ref"]] - jacobian @ dq)
    torque = jacobian.T @ force + arm.gravity(q) - 2.0 * dq
    return np.clip(torque / arm.torque_limits, -1.0, 1.0)


def run_episode(env: gym.Env, seed: int, stiffness: float, damping: float, options=None) -> dict:
    obs, info = env.reset(seed=seed, options=options)
    while True:
        obs, _, terminated, truncated, info = env.step(impedance(env, obs, stiffness, damping))
        if terminated or truncated:
            return info


# ---------------------------------------------------------------- checkers
# Every control mode on the table; the other scenes in torque mode.
CHECK_CASES = [("table", mode) for mode in MODES] + [("wall", "torque"), (None, "torque")]


@pytest.mark.parametrize(("surface", "mode"), CHECK_CASES)
def test_checkers(surface, mode):
    env = make(surface=surface, control_mode=mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # As in Gymnasium's own MuJoCo tests: unbounded observation Boxes are expected.
        warnings.filterwarnings("ignore", message=".*Box observation space (maximum|minimum).*")
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)


def test_observation_layout():
    env = make()
    layout = env.unwrapped.observation_layout
    assert list(layout) == ["q", "dq", "ee_pos", "ee_vel", "ee_pos_ref", "ee_vel_ref", "phase"]
    assert env.observation_space.shape == (27,) and env.observation_space.dtype == np.float64
    obs, _ = env.reset(seed=0)
    path = env.unwrapped.task.path
    np.testing.assert_allclose(obs[layout["ee_pos"]], path.waypoints[0], atol=1e-12)
    np.testing.assert_array_equal(obs[layout["ee_pos_ref"]], path.waypoints[0])
    for _ in range(70):
        obs, *_ = env.step(np.zeros(7))
    # The reference is evaluated at the step's nominal time k * dt (the clock's rounding drift
    # left out), which is the physics time to ~1e-15 s.
    time = env.unwrapped.data.time
    pos, vel, _ = path(round(time / env.unwrapped.dt) * env.unwrapped.dt)
    np.testing.assert_array_equal(obs[layout["ee_pos_ref"]], pos)
    np.testing.assert_array_equal(obs[layout["ee_vel_ref"]], vel)
    np.testing.assert_allclose(pos, path(time)[0], atol=1e-12)
    assert obs[layout["phase"]][0] == pytest.approx(70 * 0.02 / path.duration)


# ---------------------------------------------------------------- the scene
@pytest.mark.parametrize(("surface", "axis"), [("table", 2), ("wall", 0)])
def test_surface_collides_with_the_arm_and_the_reference_enters_it(surface, axis):
    env = make(surface=surface)
    model = env.unwrapped.model
    geom = model.geom("impedance_surface")
    assert (geom.contype[0], geom.conaffinity[0]) == (1, 2)  # the scene's collision class
    env.reset(seed=1)
    task = env.unwrapped.task
    points = task.path.waypoints
    normal = task.surface.normal
    depth = (points - task.surface.point) @ normal
    np.testing.assert_allclose(depth[1:], [-STANDOFF, -CLEARANCE, 0.03, 0.03, -STANDOFF])
    assert -0.3 <= depth[0] <= -0.1 and abs(normal[axis]) == 1.0


def test_no_surface_no_geom():
    env = make(surface=None)
    assert mujoco.mj_name2id(env.unwrapped.model, mujoco.mjtObj.mjOBJ_GEOM, "impedance_surface") < 0
    env.reset(seed=0)
    for _ in range(10):
        _, _, _, _, info = env.step(np.zeros(7))
    assert info["contact_force"] == 0.0 and info["free_motion"]


# ---------------------------------------------------------------- pulses
def test_pulse_force_is_applied_to_the_flange_body():
    env = make()
    flange = env.unwrapped.model.body("link7").id
    pulse = {"time": 0.1, "duration": 0.1, "force": [0.0, 30.0, -10.0]}
    obs, info = env.reset(seed=0, options={"disturbance": [pulse]})
    assert info["external_force"] == 0.0
    seen = []
    for k in range(12):
        _, _, _, _, info = env.step(impedance(env, obs, 400.0, 60.0))
        applied = env.unwrapped.data.xfrc_applied[flange]
        seen.append(info["external_force"])
        if 5 <= k < 10:  # steps that start at t = 0.10 ... 0.18 s
            np.testing.assert_array_equal(applied, [0.0, 30.0, -10.0, 0.0, 0.0, 0.0])
        else:
            assert not applied.any()
    np.testing.assert_allclose(seen, [0] * 5 + [np.hypot(30.0, 10.0)] * 5 + [0] * 2)
    # only the flange body is pushed
    others = np.delete(env.unwrapped.data.xfrc_applied, flange, axis=0)
    assert not others.any()


def test_sampled_pulses_are_in_free_motion_and_within_ranges():
    env = make(pulse_force=(20.0, 60.0), pulse_duration=(0.1, 0.3))
    for seed in range(10):
        env.reset(seed=seed)
        task = env.unwrapped.task
        # (a pulse that finds no free stretch for its window is left out)
        assert 1 <= len(task.pulses) <= 2
        windows = []
        for pulse in task.pulses:
            assert 20.0 <= np.linalg.norm(pulse.force) <= 60.0
            assert 5 <= pulse.stop - pulse.start <= 15  # 0.1-0.3 s at 50 Hz
            assert pulse.check == pulse.stop + 25  # recovery_time 0.5 s
            assert pulse.until == pulse.check + 10  # recovery_hold 0.2 s
            times = np.arange(pulse.start, pulse.until + 1) * 0.02
            depth = (task.path.sample(times)[0] - task.surface.point) @ task.surface.normal
            assert np.all(depth < -FREE_MARGIN)
            windows.append((pulse.start, pulse.until))
        windows.sort()
        assert all(a[1] < b[0] for a, b in itertools.pairwise(windows))


def test_no_disturbance():
    env = make()
    env.reset(seed=0, options={"disturbance": False})
    assert env.unwrapped.task.pulses == []
    for _ in range(100):
        _, _, _, _, info = env.step(np.zeros(7))
        assert info["external_force"] == 0.0
        assert not env.unwrapped.data.xfrc_applied.any()


# -------------------------------------------------------- contact force
def test_contact_force_is_measured_when_pushed_into_the_table():
    """A joint PD (gravity from env.unwrapped.arm) towards a pose 10 cm inside the table."""
    env = make(num_pulses=0)
    obs, info = env.reset(seed=0)
    assert info["contact_force"] == 0.0
    unwrapped = env.unwrapped
    arm, layout = unwrapped.arm, unwrapped.observation_layout
    goal = obs[layout["q"]].copy()
    target = obs[layout["ee_pos"]].copy()
    target[2] = 0.15  # the table top is at 0.25 m
    for _ in range(50):  # damped least squares on the arm's own model
        position, _, jacobian = arm.fk_jacobian(goal)
        jacobian = jacobian[:3]
        step = jacobian.T @ np.linalg.solve(
            jacobian @ jacobian.T + 1e-4 * np.eye(3), target - position
        )
        goal = arm.clip_to_limits(goal + step)
    for _ in range(150):
        q, dq = obs[layout["q"]], obs[layout["dq"]]
        torque = 100.0 * (goal - q) - 20.0 * dq + arm.gravity(q)
        obs, _, _, _, info = env.step(np.clip(torque / arm.torque_limits, -1, 1))
    assert info["max_contact_force"] >= info["contact_force_peak"] > 0.0
    assert info["contact_force_peak"] == max(info["contact_force_substeps"])
    assert info["contact_force"] == info["contact_force_substeps"][-1]
    assert obs[layout["ee_pos"]][2] > 0.24  # the table stops the arm
    # far beyond the 30 N limit: penalised and not a success
    assert info["max_contact_force"] > 30.0 and not info["is_success"]
    assert info["reward_force"] == pytest.approx(min(0.0, 30.0 - info["contact_force_peak"]))


def replay_contact_forces(env: gym.Env, seed: int, actions) -> list[list[float]]:
    """The arm-surface contact force during every physics substep of an episode, from an
    independent replay: the env's recorded physics states and inputs before each step, stepped
    with plain `mj_step`s on a fresh MjData, the force read from MuJoCo's own bookkeeping of the
    external forces on the arm's bodies (`mj_rnePostConstraint`'s cfrc_ext) rather than from
    the contacts."""
    unwrapped = env.unwrapped
    model = unwrapped.model
    full, inputs = mujoco.mjtState.mjSTATE_FULLPHYSICS, mujoco.mjtState.mjSTATE_USER
    env.reset(seed=seed, options={"disturbance": False})
    records = []
    for action in actions:
        before = np.empty(mujoco.mj_stateSize(model, full))
        mujoco.mj_getState(model, unwrapped.data, before, full)
        applied = unwrapped.begin_step(action)  # the step's inputs ...
        held = np.empty(mujoco.mj_stateSize(model, inputs))
        mujoco.mj_getState(model, unwrapped.data, held, inputs)
        physics = unwrapped.physics.step((model,), (unwrapped.data,))  # ... its physics,
        unwrapped.end_step(applied, physics)  # as env.step runs them
        records.append((before, held))
    data = mujoco.MjData(model)
    bodies = np.flatnonzero(model.body_rootid == model.body("base").id)
    forces = []
    for before, held in records:
        mujoco.mj_setState(model, data, before, full)
        mujoco.mj_setState(model, data, held, inputs)
        step = []
        for _ in range(unwrapped.frame_skip):
            mujoco.mj_step(model, data)  # its forces: those at the state it started from
            probe = copy.copy(data)
            mujoco.mj_rnePostConstraint(model, probe)
            step.append(float(np.linalg.norm(probe.cfrc_ext[bodies, 3:].sum(axis=0))))
        forces.append(step)
    return forces


def test_substep_contact_forces_equal_an_independent_substep_replay():
    """A stiff impedance presses and bounces on the table: every substep's contact force the
    env reports (and so its peaks and the episode's maximum) equals the force an independent
    substep-by-substep replay of the same physics finds."""
    env = make(num_pulses=0)
    obs, _ = env.reset(seed=2, options={"disturbance": False})
    actions = []
    for _ in range(160):
        action = impedance(env, obs, 4000.0, 200.0)
        actions.append(action)
        obs, *_ = env.step(action)
    replayed = replay_contact_forces(env, 2, actions)
    env.reset(seed=2, options={"disturbance": False})
    largest, peaks_differ = 0.0, 0
    for action, expected in zip(actions, replayed, strict=True):
        *_, info = env.step(action)
        np.testing.assert_allclose(info["contact_force_substeps"], expected, rtol=1e-9, atol=1e-9)
        assert info["contact_force_peak"] == max(info["contact_force_substeps"])
        largest = max(largest, info["contact_force_peak"])
        assert info["max_contact_force"] == largest
        peaks_differ += info["contact_force_peak"] > info["contact_force"] + 1.0
    assert largest > 100.0  # it pressed hard
    assert peaks_differ > 5  # steps whose peak the final substep alone would miss


def test_floor_contacts_are_not_surface_contacts():
    env = make(surface=None, num_pulses=0)
    env.reset(seed=0)
    for _ in range(100):  # no torque: the arm falls onto the floor
        _, _, _, _, info = env.step(np.zeros(7))
    assert env.unwrapped.data.ncon > 0 and info["contact_force"] == 0.0


def test_compliant_controller_passes_and_a_stiff_one_exceeds_the_limit():
    env = make()
    soft = run_episode(env, seed=2, stiffness=SOFT[0], damping=SOFT[1])
    stiff = run_episode(env, seed=2, stiffness=4000.0, damping=200.0)
    assert 5.0 < soft["max_contact_force"] < 30.0 and soft["is_success"]
    assert stiff["max_contact_force"] > 100.0 and not stiff["is_success"]
    assert soft["pulses_checked"] == soft["pulses_recovered"] == 2


def test_success_asks_the_arm_to_press_where_the_reference_is_in_the_surface():
    """A policy that stays off the surface meets the force limit but not the task: success
    needs contact at half the press steps at least (judged after the last one), and a press
    step without contact costs the whole position error."""
    env = make(control_mode="ee_delta")
    task = env.unwrapped.task
    env.reset(seed=2, options={"disturbance": False})
    last_press = int(task.rows.last_press_step[0])
    assert last_press > 0
    hover = np.zeros(3)  # the arm stays where it starts, 10-30 cm off the table
    for step in range(1, 251):
        *_, info = env.step(hover)
        assert info["max_contact_force"] == 0.0
        if info["pressing"]:
            assert info["reward_position"] == -info["position_error"]
        assert not info["is_success"], step  # the press ahead, then failed
    assert info["press_steps"] > 20 and info["press_contact_steps"] == 0
    lenient = make(control_mode="ee_delta", min_contact_fraction=0.0)
    lenient.reset(seed=2, options={"disturbance": False})
    for step in range(1, 251):
        *_, info = lenient.step(hover)
        assert info["is_success"] == (step > last_press)  # no contact asked: after the press
    soft = run_episode(make(), seed=2, stiffness=SOFT[0], damping=SOFT[1])
    assert soft["press_contact_steps"] >= 0.5 * soft["press_steps"] > 0 and soft["is_success"]


def test_an_episode_cut_short_before_its_press_fails():
    """Success is not given while the press is ahead, so an episode whose time limit comes
    before it ends unsuccessful, whatever the controller."""
    short = gym.make("ArmImpedance-v0", max_episode_steps=30)
    obs, _ = short.reset(seed=2, options={"disturbance": False})
    assert short.unwrapped.task.rows.last_press_step[0] > 30
    for step in range(1, 31):
        obs, _, _, truncated, info = short.step(impedance(short, obs, *SOFT))
        assert not info["is_success"] and truncated == (step == 30)
    assert info["max_contact_force"] <= 30.0  # (the force limit alone would have passed)


def test_pulse_recovery_decides_success():
    env = make(surface=None)
    pulse = [{"time": 0.2, "duration": 0.2, "force": [0.0, 60.0, 0.0]}]
    stiff = run_episode(env, 0, 4000.0, 200.0, options={"disturbance": pulse})
    assert stiff["is_success"] and stiff["pulses_checked"] == stiff["pulses_recovered"] == 1
    # far too soft to come back within 3 cm in 0.5 s
    limp = run_episode(env, 0, 30.0, 10.0, options={"disturbance": pulse})
    assert limp["pulses_checked"] == 1 and limp["pulses_recovered"] == 0
    assert not limp["is_success"]


def test_recovery_windows_of_given_pulses():
    """A window ends where the next pulse starts; a pulse followed by another before its check
    step has no window of its own (it is never judged while the next one pushes)."""
    env = make(surface=None)
    early = {"time": 0.2, "duration": 0.2, "force": [0.0, 60.0, 0.0]}  # check at step 45
    late = {"time": 0.6, "duration": 0.2, "force": [0.0, -60.0, 0.0]}  # starts at step 30
    env.reset(seed=0, options={"disturbance": [late, early]})
    first, second = env.unwrapped.task.pulses
    assert (first.start, first.check) == (10, 45) and first.until < first.check  # no window
    assert (second.check, second.until) == (second.stop + 25, second.stop + 35)
    stiff = run_episode(env, 0, 4000.0, 200.0, options={"disturbance": [early, late]})
    assert stiff["pulses_checked"] == stiff["pulses_recovered"] == 1 and stiff["is_success"]
    spaced = {**late, "time": 1.0}  # starts at step 50, inside the first window (45..55)
    env.reset(seed=0, options={"disturbance": [early, spaced]})
    first, _ = env.unwrapped.task.pulses
    assert (first.check, first.until) == (45, 49)


def test_reward_is_the_weighted_sum_of_its_terms():
    env = make(position_weight=2.0, force_weight=0.1, effort_weight=0.5)
    obs, _ = env.reset(seed=0)
    for _ in range(120):
        obs, reward, _, _, info = env.step(impedance(env, obs, 400.0, 60.0))
        expected = (
            2.0 * info["reward_position"] + 0.1 * info["reward_force"] + 0.5 * info["reward_effort"]
        )
        assert reward == pytest.approx(expected, rel=1e-12, abs=1e-15)
        if info["free_motion"] or info["contact_force_peak"] == 0.0:
            assert info["reward_position"] == -info["position_error"]
        else:  # in contact only the error along the surface counts
            assert -info["reward_position"] <= info["position_error"]


# ------------------------------------------------------ episode length
def test_registered_length_and_task_truncation():
    env = make()
    assert env.spec.max_episode_steps == 250 and env.unwrapped.episode_steps == 250
    env.reset(seed=0)
    flags = [env.step(np.zeros(7))[3] for _ in range(250)]
    assert flags[-1] and not any(flags[:-1])
    # under gym.make the TimeLimit decides: a shorter reference holds its end until then
    env = make(segment_durations=(0.5, 0.5, 0.5, 0.5, 0.5), hold=0.0, num_pulses=0)
    env.reset(seed=0)
    flags = [env.step(np.zeros(7))[3] for _ in range(250)]
    assert flags[-1] and not any(flags[:-1])
    # constructed directly, the task ends the episode at its own end
    from arm_envs.env import ArmImpedanceEnv

    env = ArmImpedanceEnv(segment_durations=(0.5, 0.5, 0.5, 0.5, 0.5), hold=0.0, num_pulses=0)
    env.reset(seed=0)
    flags = [env.step(np.zeros(7))[3] for _ in range(125)]
    assert flags[-1] and not any(flags[:-1])


# -------------------------------------------------------- determinism
@pytest.mark.parametrize("mode", ["torque", "ee_delta"])
def test_same_seed_same_episode(mode):
    def trace(seed):
        env = make(control_mode=mode)
        env.action_space.seed(seed)
        out = [env.reset(seed=seed)]
        out += [env.step(env.action_space.sample()) for _ in range(40)]
        return out, env.unwrapped.task.pulses

    (first, pulses_a), (second, pulses_b) = trace(5), trace(5)
    assert len(pulses_a) == 2
    for a, b in zip(pulses_a, pulses_b, strict=True):
        assert (a.start, a.stop, a.check) == (b.start, b.stop, b.check)
        np.testing.assert_array_equal(a.force, b.force)
    np.testing.assert_array_equal(first[0][0], second[0][0])
    for a, b in zip(first[1:], second[1:], strict=True):
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1:4] == b[1:4] and data_equivalence(a[4], b[4], exact=True)
    other, _ = trace(6)
    assert not np.array_equal(other[0][0], first[0][0])


# ------------------------------------------------------- reset options
def test_reset_options_honoured():
    env = make()
    layout = env.unwrapped.observation_layout
    free_move, slide = [0.05, 0.1, 0.0], [-0.08, 0.0, 0.0]
    obs, _ = env.reset(
        seed=0, options={"reference": {"start_qpos": START, "free_move": free_move, "slide": slide}}
    )
    np.testing.assert_array_equal(obs[layout["q"]], START)
    points = env.unwrapped.task.path.waypoints
    np.testing.assert_allclose(points[1, :2] - points[0, :2], free_move[:2], atol=1e-15)
    np.testing.assert_allclose(points[4] - points[3], slide, atol=1e-15)
    qpos = START + 0.02
    obs, info = env.reset(seed=0, options={"reference": {"start_qpos": START}, "qpos": qpos})
    np.testing.assert_array_equal(obs[layout["q"]], qpos)
    assert info["position_error"] > 0.01


@pytest.mark.parametrize(
    ("options", "error", "message"),
    [
        ({"pulses": []}, ValueError, r"unknown reset option.*valid: \['reference', 'disturbance'"),
        ({"reference": {"goal_pos": [0.5, 0, 0.3]}}, ValueError, "valid: .'start_qpos'"),
        ({"reference": "table"}, TypeError, "options\\['reference'\\] must be a dict"),
        ({"reference": {"start_qpos": np.full(7, 3.1)}}, ValueError, "joint limits"),
        ({"reference": {"slide": [0.1, 0.0]}}, ValueError, r"shape \(3,\)"),
        ({"disturbance": 2}, TypeError, "must be True .*, False .* or a list"),
        ({"disturbance": [{"time": 0.1, "force": [1, 0, 0]}]}, ValueError, "must be a dict with"),
        (
            {"disturbance": [{"time": -1, "duration": 0.1, "force": [1, 0, 0]}]},
            ValueError,
            r"options\['disturbance'\]\[0\]\['time'\] must be a non-negative",
        ),
        (
            {"disturbance": [{"time": 0.1, "duration": 0.1, "force": [np.inf, 0, 0]}]},
            ValueError,
            "force'\\] must be finite",
        ),
        ({"qpos": np.zeros(6)}, ValueError, r"options\['qpos'\] must have shape \(7,\)"),
    ],
)
def test_bad_reset_options(options, error, message):
    env = make()
    with pytest.raises(error, match=message):
        env.reset(seed=0, options=options)


# ---------------------------------------------------------- bad kwargs
@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        (
            {"surface": "floor"},
            ValueError,
            r"unknown surface 'floor'; valid: \['table', 'wall', None",
        ),
        ({"penetration": -0.01}, ValueError, "penetration must be a non-negative number"),
        ({"pulse_force": (60.0, 20.0)}, ValueError, "pulse_force must be a non-negative .* low <="),
        ({"pulse_duration": (0.0, 0.1)}, ValueError, "pulse_duration must be a positive"),
        ({"pulse_force": 30.0}, TypeError, r"pulse_force must be a \(low, high\) pair"),
        ({"num_pulses": -1}, ValueError, "num_pulses must be non-negative"),
        ({"num_pulses": 1.5}, TypeError, "num_pulses must be an int"),
        ({"segment_durations": (1.0, 1.0)}, ValueError, "segment_durations must have 5 entries"),
        ({"segment_durations": (1, 1, 0, 1, 1)}, ValueError, r"segment_durations\[2\] must be"),
        ({"force_limit": 0.0}, ValueError, "force_limit must be a positive number"),
        ({"min_contact_fraction": 1.5}, ValueError, r"min_contact_fraction must be a number in"),
        ({"return_tolerance": -1.0}, ValueError, "return_tolerance must be a positive"),
        ({"surface_timeconst": 0.0}, ValueError, "surface_timeconst must be a positive"),
        ({"control_mode": "force"}, ValueError, r"unknown control_mode 'force'; valid:"),
    ],
)
def test_bad_kwargs(kwargs, error, message):
    with pytest.raises(error, match=message):
        make(**kwargs)


def test_unknown_kwarg_is_a_type_error():
    with pytest.raises(TypeError, match="pulse_forces"):
        ArmImpedanceEnv(pulse_forces=(10.0, 20.0))


# ------------------------------------------------ divergence, rendering
def test_divergence_truncates_and_reset_is_clean():
    env = make()
    env.reset(seed=0)
    # beyond MuJoCo's bounds on purpose
    env.unwrapped.set_state(env.unwrapped.data.qpos, np.full(7, 1e12))
    obs, reward, terminated, truncated, info = env.step(np.zeros(7))
    assert truncated and not terminated and info["diverged"]
    assert np.all(np.isfinite(obs)) and reward == 0.0
    obs, info = env.reset(seed=0)
    assert info["max_contact_force"] == 0.0 and not env.unwrapped.data.xfrc_applied.any()
    _, _, _, truncated, info = env.step(np.zeros(7))
    assert not truncated and "diverged" not in info


def test_rgb_frames_render_and_show_the_surface():
    frames = {}
    for surface in ("table", "wall", None):
        env = make(surface=surface, render_mode="rgb_array", width=160, height=120)
        env.reset(seed=0)
        frames[surface] = env.render()
        env.close()
    for frame in frames.values():
        assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8 and frame.std() > 10
    assert np.abs(frames["table"].astype(int) - frames[None].astype(int)).mean() > 1.0
    # the wall gets a side view (azimuth 90), since the default camera would look at the arm
    # through it: its frame is the one WALL_CAMERA_CONFIG's camera renders
    assert WALL_CAMERA_CONFIG["azimuth"] == 90.0
    views = {}
    for name, config in (("default", None), ("wall", WALL_CAMERA_CONFIG)):
        kwargs = {} if config is None else {"default_camera_config": config}
        env = make(surface="wall", render_mode="rgb_array", width=96, height=72, **kwargs)
        env.reset(seed=0)
        views[name] = env.render()
        env.close()
    np.testing.assert_array_equal(views["default"], views["wall"])


def test_stepped_past_its_end_the_episode_counts_each_recovery_check_once():
    """A raw env stepped on past truncation: a recovery check counts once, and no pulse is
    felt once the schedule has ended."""
    from arm_envs.env import ArmImpedanceEnv

    env = ArmImpedanceEnv()
    pulse = {"time": 4.32, "duration": 0.2, "force": [5.0, 0.0, 0.0]}
    env.reset(seed=3, options={"disturbance": [pulse]})
    checked = []
    for _ in range(env.task.episode_steps + 20):  # past the recovery window's end
        info = env.step(np.zeros(7))[4]
        checked.append(info["pulses_checked"])
    assert checked[-1] == 1
    assert info["external_force"] == 0.0


# ------------------------------------------------------- the contact sensor
def summed_contact_force(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """The norm of the arm-surface contact force summed over MuJoCo's contacts
    (`mj_contactForce` rotated into the world frame), as the task computed it before it read a
    contact sensor: the reference the sensor is checked against."""
    surface = model.geom("impedance_surface").id
    root = model.body("base").id
    arm = set(np.flatnonzero(model.body_rootid[model.geom_bodyid] == root).tolist())
    total, wrench = np.zeros(3), np.zeros(6)
    for i in range(data.ncon):
        contact = data.contact[i]
        g1, g2 = contact.geom
        if contact.efc_address < 0 or not (
            (g1 == surface and g2 in arm) or (g2 == surface and g1 in arm)
        ):
            continue
        mujoco.mj_contactForce(model, data, i, wrench)
        total += contact.frame.reshape(3, 3).T @ wrench[:3]
    return float(np.linalg.norm(total))


def test_the_contact_sensor_reads_the_summed_contact_forces_at_every_substep():
    """The contact sensor (between the surface and the arm's subtree, net force) gives at every
    substep the force the sum over MuJoCo's arm-surface contacts gives, to 1e-9 relative, and
    the env reports exactly the sensor's: a stiff press with bounces, replayed substep by
    substep with plain `mj_step`s from the env's recorded states and inputs."""
    env = make(num_pulses=0)
    unwrapped = env.unwrapped
    model = unwrapped.model
    sensor = model.sensor("impedance_contact_force")
    assert sensor.type[0] == mujoco.mjtSensor.mjSENS_CONTACT and sensor.dim[0] == 3
    assert model.body(sensor.refid[0]).name == "base"  # the arm's subtree
    full, inputs = mujoco.mjtState.mjSTATE_FULLPHYSICS, mujoco.mjtState.mjSTATE_USER
    obs, _ = env.reset(seed=2, options={"disturbance": False})
    data = mujoco.MjData(model)
    before = np.empty(mujoco.mj_stateSize(model, full))
    held = np.empty(mujoco.mj_stateSize(model, inputs))
    adr = slice(sensor.adr[0], sensor.adr[0] + 3)
    touching, largest = 0, 0.0
    for _ in range(160):
        action = impedance(env, obs, 4000.0, 200.0)
        mujoco.mj_getState(model, unwrapped.data, before, full)
        action = unwrapped.begin_step(action)
        mujoco.mj_getState(model, unwrapped.data, held, inputs)
        records = unwrapped.physics.step((model,), (unwrapped.data,))
        obs, _, _, _, info = unwrapped.end_step(action, records)
        mujoco.mj_setState(model, data, before, full)
        mujoco.mj_setState(model, data, held, inputs)
        for reported in info["contact_force_substeps"]:
            mujoco.mj_step(model, data)
            force = data.sensordata[adr]
            assert reported == np.sqrt(np.vecdot(force, force))  # the sensor, exactly
            summed = summed_contact_force(model, data)
            assert reported == pytest.approx(summed, rel=1e-9, abs=1e-9)
            touching += summed > 0.0
            largest = max(largest, summed)
    assert touching > 100 and largest > 100.0  # it pressed, hard


def test_the_reset_state_reads_its_contact_force_from_the_sensor():
    """A reset with the arm resting on the table reports the reset state's contact force: the
    sensor's, computed by the reset's mj_forward."""
    env = make(num_pulses=0)
    unwrapped = env.unwrapped
    env.reset(seed=0, options={"disturbance": False})
    for _ in range(100):  # no torque: the arm sags onto the table
        *_, info = env.step(np.zeros(7))
    assert info["contact_force"] > 1.0
    pressed = unwrapped.data.qpos.copy()
    _, info = env.reset(seed=0, options={"qpos": pressed, "disturbance": False})
    expected = summed_contact_force(unwrapped.model, unwrapped.data)
    assert expected > 1.0
    assert info["contact_force"] == pytest.approx(expected, rel=1e-9, abs=1e-9)
