"""The evaluator's metrics on synthetic traces whose answers are known (no simulation).

Each trace is built so that a plausible wrong definition gives a different number: the strict
success window's edges, peaks read at the final substep instead of every substep, rates
averaged per episode instead of pooled over steps, tilt over every step instead of contact ones.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from baselines import compare
from baselines.config import ConfigError
from baselines.evaluate import episode_metrics, format_table, held_within, summarise
from baselines.output_names import entry_slug
from baselines.plots import contact_force_series, plot_contact_force, plot_episode
from baselines.rollout import EpisodeTrace

DT = 0.02  # the envs' step: 50 Hz
SUBSTEPS = 10
LIMITS = np.full(7, 100.0)


def trace_of(infos: list[dict[str, Any]], dt: float = DT, record: bool = False) -> EpisodeTrace:
    """A trace of `infos` (one per step) with zero torques, as run_episode records it."""
    count = len(infos)
    trace = EpisodeTrace(
        tau=[np.zeros(7)] * count,
        infos=infos,
        predict_seconds=[1e-5] * count,
        rewards=[0.0] * count,
        dt=dt,
        substep_seconds=dt / SUBSTEPS,
        force_limit=30.0,
    )
    if record:  # the observations: one per step start, plus the final state
        trace.time = [k * dt for k in range(count + 1)]
        trace.q = trace.dq = [np.zeros(7)] * (count + 1)
        trace.ee_pos = trace.ee_vel = [np.zeros(3)] * (count + 1)
        trace.desired = [{}] * (count + 1)
    return trace


def metrics_of(infos: list[dict[str, Any]], dt: float = DT) -> dict[str, float]:
    return episode_metrics(trace_of(infos, dt), dt, LIMITS)


def error_trace(errors: np.ndarray, key: str = "distance") -> list[dict[str, Any]]:
    return [{key: float(e), "is_success": bool(e < 0.05)} for e in errors]


# ----------------------------------------------------------------- strict success


@pytest.mark.parametrize("key", ["distance", "ee_error", "position_error"])
def test_error_held_in_the_last_half_second_counts_at_1cm(key):
    # 100 steps (2 s): 2 cm until the last 0.5 s, then 0.5 cm. The window is the 26 step ends
    # at T - 0.5 s ... T (steps 74..99); step 73 ends 0.52 s before the end.
    errors = np.full(100, 0.02)
    errors[74:] = 0.005
    metrics = metrics_of(error_trace(errors, key))
    assert metrics["success_at_1cm"] == 1.0
    assert metrics["success_at_1mm"] == 0.0  # 5 mm is not within 1 mm


def test_one_step_over_the_threshold_inside_the_window_fails():
    errors = np.full(100, 0.005)
    errors[90] = 0.012
    assert metrics_of(error_trace(errors))["success_at_1cm"] == 0.0
    errors[90] = 0.005
    errors[60] = 0.5  # before the window: does not count
    assert metrics_of(error_trace(errors))["success_at_1cm"] == 1.0


def test_the_window_includes_the_step_ending_exactly_half_a_second_before_the_end():
    errors = np.full(100, 0.005)
    errors[74] = 0.012  # ends at 1.5 s = T - 0.5 s: inside
    assert not held_within(errors, DT, 0.01)
    errors[74], errors[73] = 0.005, 0.012  # ends at 1.48 s: outside
    assert held_within(errors, DT, 0.01)
    # the step count follows dt: at 0.1 s steps the window is the last 6 step ends
    coarse = np.full(20, 0.005)
    coarse[14] = 0.012
    assert not held_within(coarse, 0.1, 0.01)
    coarse[14], coarse[13] = 0.005, 0.012
    assert held_within(coarse, 0.1, 0.01)


def test_short_or_nan_episodes_do_not_count_and_the_env_success_is_kept():
    assert not held_within(np.full(24, 0.0), DT, 0.01)  # 0.48 s: never held for 0.5 s
    assert held_within(np.full(25, 0.0), DT, 0.01)  # exactly 0.5 s
    errors = np.full(100, 0.005)
    errors[-1] = np.nan
    assert not held_within(errors, DT, 0.01)
    # the env's own is_success (here: < 5 cm at the final step) stays as it was
    late = np.full(100, 0.02)
    metrics = metrics_of(error_trace(late))
    assert metrics["success"] == 1.0 and metrics["success_at_1cm"] == 0.0


def test_summary_success_rates_at_1cm_and_1mm():
    good = np.full(100, 0.0005)  # both
    cm_only = np.full(100, 0.005)  # at 1 cm only
    late = np.full(100, 0.0005)
    late[95] = 0.011  # neither
    episodes = [metrics_of(error_trace(e)) for e in (good, cm_only, late, cm_only)]
    summary = summarise(episodes)
    assert summary["success_rate_at_1cm"] == pytest.approx(3 / 4)
    assert summary["success_rate_at_1mm"] == pytest.approx(1 / 4)
    assert summary["success_rate"] == 1.0


def test_the_error_key_is_the_envs_and_the_first_present():
    # track reports joint_error (NaN for a task reference) and ee_error: ee_error decides
    infos = [{"joint_error": np.nan, "ee_error": 0.005, "is_success": True}] * 50
    assert metrics_of(infos)["success_at_1cm"] == 1.0
    # reach reports distance only
    assert "success_at_1cm" in metrics_of([{"distance": 0.0}] * 30)
    # an env with none of the keys: no strict success at all
    assert "success_at_1cm" not in metrics_of([{"is_success": True}] * 30)


# ----------------------------------------------------------------- contact force and tilt


def contact_info(final: float, substeps: list[float], tilt: float = 0.0) -> dict[str, Any]:
    return {
        "position_error": 0.001,
        "contact_force": final,
        "contact_force_peak": max(substeps),
        "contact_force_substeps": np.array(substeps),
        "tool_tilt": tilt,
        "is_success": True,
    }


def flat(value: float) -> list[float]:
    return [value] * SUBSTEPS


def test_peak_contact_force_reads_every_substep_and_the_final_substep_apart():
    spike = [0.0, 10.0, 45.0, 20.0, 12.0, 12.0, 12.0, 12.0, 12.0, 12.0]  # 45 N mid-step
    infos = [contact_info(0.0, flat(0.0)), contact_info(12.0, spike), contact_info(25.0, flat(25))]
    metrics = metrics_of(infos)
    assert metrics["peak_contact_force"] == 45.0
    assert metrics["peak_contact_force_final_substep"] == 25.0
    other = metrics_of([contact_info(5.0, flat(5.0))] * 3)
    summary = summarise([metrics, other])
    assert summary["peak_contact_force_max"] == 45.0
    assert summary["peak_contact_force_mean"] == pytest.approx(25.0)
    assert summary["peak_contact_force_final_substep_max"] == 25.0
    assert summary["peak_contact_force_final_substep_mean"] == pytest.approx(15.0)


def test_peak_from_the_substeps_where_the_env_reports_no_peak_key():
    infos = [contact_info(3.0, [1.0, 33.0, 3.0])]
    del infos[0]["contact_force_peak"]
    assert metrics_of(infos)["peak_contact_force"] == 33.0


def test_an_env_with_only_the_final_substep_force_keeps_the_old_metric():
    infos = [{"position_error": 0.0, "contact_force": f} for f in (0.0, 7.0, 3.0)]
    metrics = metrics_of(infos)
    assert metrics["peak_contact_force"] == metrics["peak_contact_force_final_substep"] == 7.0
    assert "tilt_at_contact_deg_mean" not in metrics  # no tool_tilt: no tilt column


def test_tilt_counts_only_steps_with_contact():
    free = contact_info(0.0, flat(0.0), tilt=1.0)  # 57 deg in free motion: not at contact
    # contact at an early substep only (the final one reads 0 N) still counts as contact
    brush = contact_info(0.0, [0.0, 2.0, *flat(0.0)[2:]], tilt=np.radians(12.0))
    pressing = contact_info(20.0, flat(20.0), tilt=np.radians(6.0))
    metrics = metrics_of([free, brush, pressing, pressing, free])
    assert metrics["contact_steps"] == 3
    assert metrics["tilt_at_contact_deg_mean"] == pytest.approx(8.0)
    assert metrics["tilt_at_contact_deg_max"] == pytest.approx(12.0)


def test_tilt_is_pooled_over_the_contact_steps_of_every_episode():
    a = metrics_of([contact_info(5.0, flat(5.0), tilt=np.radians(10.0))] * 2)
    b = metrics_of([contact_info(5.0, flat(5.0), tilt=np.radians(20.0))] * 6)
    none = metrics_of([contact_info(0.0, flat(0.0), tilt=1.0)] * 4)
    assert np.isnan(none["tilt_at_contact_deg_mean"]) and none["contact_steps"] == 0
    summary = summarise([a, b, none])
    # (2 * 10 + 6 * 20) / 8 = 17.5 deg; the mean of the episodes' means would be 15
    assert summary["tilt_at_contact_deg_mean"] == pytest.approx(17.5)
    assert summary["tilt_at_contact_deg_max"] == pytest.approx(20.0)
    assert np.isnan(summarise([none])["tilt_at_contact_deg_mean"])


def test_press_metrics_say_whether_a_policy_touched_the_surface_where_asked_to():
    free = {**contact_info(0.0, flat(0.0)), "pressing": False}
    touching = {**contact_info(10.0, flat(10.0)), "pressing": True}
    hovering = {**contact_info(0.0, flat(0.0)), "pressing": True}
    bumped = {**contact_info(0.0, flat(30.0)), "pressing": False}  # contact off the press
    metrics = metrics_of([free, touching, hovering, hovering, touching, bumped])
    assert metrics["press_contact_fraction"] == pytest.approx(0.5)  # 2 of the 4 press steps
    assert metrics["press_force_mean"] == pytest.approx(5.0)  # (10 + 0 + 0 + 10) / 4
    never = metrics_of([free, hovering, hovering])
    assert never["press_contact_fraction"] == 0.0 and never["press_force_mean"] == 0.0
    assert "press_contact_fraction" not in metrics_of([free, bumped])  # nothing to press
    summary = summarise([metrics, never])
    assert summary["press_contact_fraction_mean"] == pytest.approx(0.25)
    assert summary["press_force_mean"] == pytest.approx(2.5)


def _agent_with_record(directory, env_id, kwargs, run_json_kwargs=None):
    """An agent directory whose model.onnx records `kwargs` (a shipped export, its metadata
    rewritten), with a run.json that says `run_json_kwargs` (default: the same)."""
    import onnx

    directory.mkdir()
    model = onnx.load(str(Path(__file__).parent.parent / "data/agents/ArmTrack-v0_ppo/model.onnx"))
    for prop in model.metadata_props:
        if prop.key == "arm_envs.env_kwargs":
            prop.value = json.dumps(kwargs)
        elif prop.key == "arm_envs.env_id":
            prop.value = env_id
        elif prop.key == "arm_envs.control_mode":
            prop.value = kwargs["control_mode"]
    onnx.save(model, str(directory / "model.onnx"))
    meta = {"algo": "ppo", "env_id": env_id, "env_kwargs": run_json_kwargs or kwargs}
    (directory / "run.json").write_text(json.dumps(meta))


def test_shipped_agents_fit_only_the_entries_of_their_task_settings(tmp_path, monkeypatch):
    for name, kwargs in (
        ("joint_agent", {"control_mode": "torque_gravcomp", "reference": "joint"}),
        ("task_agent", {"control_mode": "ee_delta", "reference": "task"}),
        ("reach_agent", {"control_mode": "ee_delta", "kp": 100.0}),
    ):
        env_id = "ArmReach-v0" if name == "reach_agent" else "ArmTrack-v0"
        _agent_with_record(tmp_path / name, env_id, kwargs)
    monkeypatch.setattr(compare, "AGENTS_DIR", tmp_path)
    joint = compare.shipped_agents("ArmTrack-v0", {"control_mode": "torque", "reference": "joint"})
    assert joint == [
        (
            f"ppo:{tmp_path / 'joint_agent'}",
            {"control_mode": "torque_gravcomp", "reference": "joint"},
        )
    ]
    task = compare.shipped_agents("ArmTrack-v0", {"control_mode": "torque", "reference": "task"})
    assert [spec for spec, _ in task] == [f"ppo:{tmp_path / 'task_agent'}"]
    reach = compare.shipped_agents("ArmReach-v0", {"control_mode": "torque"})
    # (the servo gains are the agent's, like its control mode)
    assert reach == [(f"ppo:{tmp_path / 'reach_agent'}", {"control_mode": "ee_delta", "kp": 100.0})]
    # An entry's setting the agent's run.json leaves out is compared with the env's default: the
    # joint agent (reference "joint", the default) fits an entry that names no reference.
    assert [s for s, _ in compare.shipped_agents("ArmTrack-v0", {"control_mode": "torque"})] == [
        f"ppo:{tmp_path / 'joint_agent'}"
    ]
    # and an agent (whose record names no task setting: trained on the defaults) does not fit
    # an entry with other task settings
    assert compare.shipped_agents("ArmReach-v0", {"distance_threshold": 0.01}) == []


def test_a_run_json_beside_an_agent_changes_nothing_of_how_it_is_scored(tmp_path, monkeypatch):
    _agent_with_record(
        tmp_path / "ArmReach-v0_ppo",
        "ArmReach-v0",
        {"control_mode": "ee_delta"},
        run_json_kwargs={"control_mode": "ee_delta", "distance_threshold": 1.0, "xml_file": "x"},
    )
    # a run.json that names another env and algorithm, or none at all, or garbage
    _agent_with_record(tmp_path / "b", "ArmReach-v0", {"control_mode": "ee_delta"})
    (tmp_path / "b" / "run.json").write_text(json.dumps({"algo": "sac", "env_id": "ArmTrack-v0"}))
    _agent_with_record(tmp_path / "c", "ArmReach-v0", {"control_mode": "ee_delta"})
    (tmp_path / "c" / "run.json").unlink()
    _agent_with_record(tmp_path / "d", "ArmReach-v0", {"control_mode": "ee_delta"})
    (tmp_path / "d" / "run.json").write_text("{not json")
    monkeypatch.setattr(compare, "AGENTS_DIR", tmp_path)
    assert compare.shipped_agents("ArmReach-v0", {"control_mode": "torque"}) == [
        (f"ppo:{tmp_path / name}", {"control_mode": "ee_delta"})
        for name in ("ArmReach-v0_ppo", "b", "c", "d")
    ]
    assert compare.shipped_agents("ArmTrack-v0", {"control_mode": "torque"}) == []
    label = compare.agent_label(f"ppo:{tmp_path / 'ArmReach-v0_ppo_dr'}", {}, "ArmReach-v0")
    assert label == "ppo_dr (torque)"


# ----------------------------------------------------------------- violations


def safety_info(
    velocity: bool = False,
    limit: bool = False,
    saturation: bool = False,
    ratio: float = 0.5,
    stop: str | None = None,
) -> dict[str, Any]:
    info: dict[str, Any] = {
        "distance": 0.1,
        "joint_velocity_violation": velocity,
        "joint_limit_violation": limit,
        "torque_saturation": saturation,
        "peak_joint_speed_ratio": ratio,
    }
    if stop is not None:
        info["safety_stop"] = stop
    return info


def test_strict_success_needs_the_envs_own_success_and_no_safety_stop():
    """Held within 1 mm for the last 0.5 s counts only where the env's own rule succeeds (on
    ArmImpedance-v0: the force limit and the recoveries) and no safety stop ended the episode."""
    held = [{"position_error": 0.0005, "is_success": True} for _ in range(40)]
    assert metrics_of(held)["success_at_1mm"] == 1.0
    crushed = [{**info, "is_success": False} for info in held]  # e.g. beyond the force limit
    assert metrics_of(crushed)["success_at_1cm"] == metrics_of(crushed)["success_at_1mm"] == 0.0
    stopped = [dict(info) for info in held]
    stopped[-1]["safety_stop"] = "joint4 velocity 1.5 rad/s beyond its limit 1.309 rad/s"
    assert metrics_of(stopped)["success_at_1cm"] == 0.0
    assert metrics_of(stopped)["success"] == 0.0  # a halted robot has not done its task
    assert metrics_of(held)["success"] == 1.0


def test_violation_rates_are_the_fraction_of_steps():
    infos = [safety_info() for _ in range(10)]
    for k in (2, 5, 6):
        infos[k] = safety_info(velocity=True, ratio=1.3)
    infos[6]["torque_saturation"] = True
    infos[8] = safety_info(ratio=0.9)
    metrics = metrics_of(infos)
    assert metrics["joint_velocity_violation_rate"] == pytest.approx(0.3)
    assert metrics["joint_limit_violation_rate"] == 0.0
    assert metrics["torque_saturation_rate"] == pytest.approx(0.1)
    assert metrics["violation"] == 1.0
    assert metrics["peak_joint_speed_ratio"] == pytest.approx(1.3)
    assert metrics["safety_stop"] == 0.0


def test_violation_rates_pool_the_steps_and_episodes_count_any_violation():
    three_of_ten = [safety_info(limit=k < 3) for k in range(10)]
    clean = [safety_info(ratio=0.2) for _ in range(30)]
    saturated = [safety_info(saturation=k == 0, ratio=0.7) for k in range(10)]
    summary = summarise([metrics_of(e) for e in (three_of_ten, clean, saturated, clean)])
    # 3 of 80 steps (the mean of the episodes' rates would be 0.075)
    assert summary["joint_limit_violation_rate"] == pytest.approx(3 / 80)
    assert summary["torque_saturation_rate"] == pytest.approx(1 / 80)
    assert summary["joint_velocity_violation_rate"] == 0.0
    # only the range violation counts: saturation is the drives' own limit, not a violation
    assert summary["episodes_with_violation_rate"] == pytest.approx(1 / 4)
    assert summary["peak_joint_speed_ratio_max"] == pytest.approx(0.7)
    assert summary["safety_stop_rate"] == 0.0


def test_safety_stop_rate_counts_the_episodes_a_stop_ended():
    stopped = [safety_info() for _ in range(4)] + [
        safety_info(velocity=True, ratio=1.1, stop="joint 4 (a4): |dq| 1.44 > 1.309 rad/s")
    ]
    running = [safety_info(stop="") for _ in range(20)]  # an empty reason is no stop
    episodes = [metrics_of(e) for e in (stopped, running, running, running)]
    assert episodes[0]["safety_stop"] == 1.0 and episodes[1]["safety_stop"] == 0.0
    summary = summarise(episodes)
    assert summary["safety_stop_rate"] == pytest.approx(0.25)
    assert summary["joint_velocity_violation_rate"] == pytest.approx(1 / 65)
    assert summary["episode_steps_mean"] == pytest.approx(65 / 4)


def test_an_env_without_the_new_keys_gives_no_new_column():
    metrics = metrics_of([{"distance": 0.2, "is_success": False}] * 40)
    summary = summarise([metrics, metrics])
    for key in (
        "joint_velocity_violation_rate",
        "joint_limit_violation_rate",
        "torque_saturation_rate",
        "episodes_with_violation_rate",
        "peak_joint_speed_ratio_max",
        "safety_stop_rate",
        "peak_contact_force_max",
        "peak_contact_force_final_substep_max",
        "tilt_at_contact_deg_mean",
    ):
        assert key not in summary
    for key in ("success_rate", "final_distance_mean", "torque_rms_nm_mean", "predict_us_median"):
        assert key in summary  # the existing metrics stay
    assert "success_rate_at_1cm" in format_table([{"policy": "p", "metrics": summary}])


def test_episodes_with_different_keys_summarise_without_a_crash():
    with_safety = metrics_of([safety_info(velocity=True)] * 10)
    without = metrics_of([{"distance": 0.1}] * 10)
    summary = summarise([with_safety, without])
    assert summary["joint_velocity_violation_rate"] == 1.0  # the episode that reports it


# ----------------------------------------------------------------- the contact-force plot


def test_contact_force_series_has_substep_times():
    infos = [contact_info(float(k), [k + j / 10 for j in range(SUBSTEPS)]) for k in range(3)]
    trace = trace_of(infos, record=True)
    times, forces, per_substep = contact_force_series(trace)
    assert per_substep and times.shape == forces.shape == (3 * SUBSTEPS,)
    # substep j of step k at k * dt + j * timestep (the force that acted from then on)
    np.testing.assert_allclose(times[:SUBSTEPS], np.arange(SUBSTEPS) * DT / SUBSTEPS)
    np.testing.assert_allclose(times[::SUBSTEPS], [0.0, DT, 2 * DT])
    assert forces[SUBSTEPS + 3] == pytest.approx(1.3)


@pytest.mark.slow
def test_contact_force_plot_for_impedance_and_none_for_reach(tmp_path):
    from PIL import Image

    rng = np.random.default_rng(0)
    infos = [contact_info(20.0, list(20 + 15 * rng.random(SUBSTEPS))) for _ in range(100)]
    paths = plot_episode(trace_of(infos, record=True), tmp_path / "impedance", title="synthetic")
    assert tmp_path / "impedance" / "contact_force.png" in paths
    pixels = np.asarray(Image.open(tmp_path / "impedance" / "contact_force.png").convert("L"))
    assert pixels.astype(float).std() > 10  # lines and labels, not a blank canvas
    reach = plot_episode(trace_of([{"distance": 0.1}] * 10, record=True), tmp_path / "reach")
    assert len(reach) == 4 and not (tmp_path / "reach" / "contact_force.png").exists()
    assert plot_contact_force(trace_of([{"distance": 0.1}] * 3), tmp_path / "x.png") is None


def test_the_force_limit_line_is_drawn_at_the_tasks_limit(tmp_path, monkeypatch):
    import matplotlib.axes

    drawn: list[float] = []
    original = matplotlib.axes.Axes.axhline

    def record(self, y=0, *args, **kwargs):
        drawn.append(y)
        return original(self, y, *args, **kwargs)

    monkeypatch.setattr(matplotlib.axes.Axes, "axhline", record)
    trace = trace_of([contact_info(5.0, flat(5.0))] * 5, record=True)
    trace.force_limit = 42.0
    plot_contact_force(trace, tmp_path / "a.png")
    trace.force_limit = None
    plot_contact_force(trace, tmp_path / "b.png")
    assert drawn == [42.0, 30.0]


# ----------------------------------------------------------------- the comparison's columns


def result_of(summary: dict[str, float]) -> dict[str, Any]:
    return {"policy": "p", "metrics": summary}


def test_comparison_columns_per_env():
    everything = {key: 0.0 for table in compare.TABLE_METRICS.values() for key in table}
    everything.update(safety_stop_rate=0.0, return_mean=0.0, position_error_rms_mean=0.0)
    results = [result_of(everything)]
    reach = compare.table_columns({"env": "ArmReach-v0"}, results)
    assert reach[:4] == [
        "success_rate",
        "success_rate_at_1cm",
        "success_rate_at_1mm",
        "final_distance_mean",
    ]
    for column in ("joint_velocity_violation_rate", "peak_joint_speed_ratio_max"):
        assert column in reach
    assert "torque_rms_nm_mean" in reach and "predict_us_median" in reach
    impedance = compare.table_columns({"env": "ArmImpedance-v0"}, results)
    for column in (
        "peak_contact_force_max",
        "peak_contact_force_final_substep_max",
        "tilt_at_contact_deg_mean",
        "torque_saturation_rate",
    ):
        assert column in impedance
    assert "success_rate_at_1mm" not in impedance and "final_distance_mean" not in impedance
    track = compare.table_columns({"env": "ArmTrack-v0"}, results)
    assert "ee_error_rms_mean" in track and "peak_contact_force_max" not in track
    assert all("safety_stop_rate" not in c for c in (reach, track, impedance))
    stopping = {"env": "ArmReach-v0", "env_kwargs": {"safety_stop": True}}
    assert compare.table_columns(stopping, results)[-1] == "safety_stop_rate"


def test_comparison_columns_only_those_reported_and_the_entrys_own():
    old = [result_of({"success_rate": 1.0, "final_distance_mean": 0.001})]
    assert compare.table_columns({"env": "ArmReach-v0"}, old) == [
        "success_rate",
        "final_distance_mean",
    ]
    entry = {"env": "ArmReach-v0", "metrics": ["final_distance_mean", "nonexistent"]}
    assert compare.table_columns(entry, old) == ["final_distance_mean"]


def test_comparison_config_metrics_must_be_a_list_of_names(tmp_path):
    path = tmp_path / "compare.yaml"
    path.write_text("comparisons:\n  - env: ArmReach-v0\n    metrics: success_rate\n")
    with pytest.raises(ConfigError, match="'metrics' must be a list of metric names"):
        compare.load_entries(path)


def test_entries_differing_in_a_non_string_kwarg_get_their_own_files():
    assert compare.entry_slug is entry_slug  # where baselines.watch imports it from
    assert compare.entry_slug("ArmTrack-v0", {"control_mode": "torque", "reference": "task"}) == (
        "ArmTrack-v0_torque_task"
    )
    plain = compare.entry_slug("ArmReach-v0", {"control_mode": "torque"})
    stopping = compare.entry_slug("ArmReach-v0", {"control_mode": "torque", "safety_stop": True})
    assert plain == "ArmReach-v0_torque" and stopping == "ArmReach-v0_torque_safety_stop"
    assert compare.entry_slug("ArmReach-v0", {"frame_skip": 5}) == "ArmReach-v0_frame_skip-5"


@pytest.mark.slow
def test_comparison_writes_each_entrys_table_beside_the_whole(tmp_path, monkeypatch):
    """comparison.md holds every table, <entry>.md each one with its chart, and the JSON every
    result: the files the README links."""
    monkeypatch.setattr(compare, "shipped_agents", lambda env_id, env_kwargs: [])  # classical only
    config = tmp_path / "tiny.yaml"
    config.write_text(
        "comparisons:\n"
        "  - env: ArmReach-v0\n"
        "    env_kwargs: {control_mode: torque, max_episode_steps: 30}\n"
        "    policies: [ik, joint_trajectory]\n"
        "    episodes: 1\n"
        "  - env: ArmTrack-v0\n"
        "    env_kwargs: {reference: joint, max_episode_steps: 30}\n"
        "    policies: [computed_torque]\n"
        "    episodes: 1\n"
    )
    out = tmp_path / "out"
    assert compare.main(["--config", str(config), "--out", str(out)]) == 0
    whole = (out / "comparison.md").read_text()
    sections = whole.split("\n### ")
    assert len(sections) == 2 and sections[0].startswith("### ArmReach-v0")
    for stem, section in (
        ("ArmReach-v0_torque_max_episode_steps-30", sections[0]),
        ("ArmTrack-v0_joint_max_episode_steps-30", "### " + sections[1]),
    ):
        entry = (out / f"{stem}.md").read_text()
        assert entry == f"{section.rstrip()}\n\n![{stem}]({stem}.png)\n"
        assert (out / f"{stem}.png").is_file()
    reach_rows = [line for line in sections[0].splitlines() if line.startswith("| ")]
    assert [row.split(" | ")[0] for row in reach_rows] == ["| policy", "| ik", "| joint_trajectory"]
    results = json.loads((out / "comparison.json").read_text())
    assert [r["policy"] for r in results] == ["ik", "joint_trajectory", "computed_torque"]


def test_an_agents_label_names_the_control_mode_settings_it_changed():
    assert compare.agent_label("sac:d", {"control_mode": "ee_delta"}, "ArmReach-v0") == (
        "sac (ee_delta)"
    )
    soft = {"control_mode": "ee_delta", "kp": [1.0] * 7, "kd": [0.1] * 7, "ee_max_step": 0.02}
    # (ee_max_step at its default is not named)
    assert compare.agent_label("ppo:d", soft, "ArmImpedance-v0") == "ppo (ee_delta; kp, kd)"
