"""The robustness study (baselines.robustness): its config's checks, its cells, identical results
on 1 and 2 Ray workers, and the quick study end to end."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import pytest
import yaml

from baselines.config import ConfigError
from baselines.robustness import ROBUSTNESS_YAML, cells_of, load_study, main, run_cells

TINY = """
episodes: 2
seed: 5
axes:
  payload: {field: payload_mass, levels: [0.0, 4.0], fixed: {payload_com: [0, 0, 0.05]}}
  delay: {field: action_delay, levels: [0, 2]}
entries:
  - env: ArmReach-v0
    env_kwargs: {control_mode: torque}
    policies: [computed_torque, osc]
    agents: [onnx:data/agents/ArmReach-v0_ppo/model.onnx]
"""


def _config(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "study.yaml"
    path.write_text(textwrap.dedent(text))
    return path


def test_the_shipped_study_and_its_quick_slice_load():
    study = load_study(ROBUSTNESS_YAML)
    assert {axis.name for axis in study.axes} >= {
        "payload",
        "link_mass",
        "friction",
        "torque_gain",
        "delay",
        "noise",
        "surface_offset",
    }
    envs = {entry.env for entry in study.entries}
    assert envs == {"ArmReach-v0", "ArmTrack-v0", "ArmImpedance-v0"}
    # RL on every env, and domain-randomised agents beside the nominal ones for reach and impedance
    agents = {env: [] for env in envs}
    for entry in study.entries:
        agents[entry.env] += [policy for policy in entry.policies if ":" in policy]
    for env, specs in agents.items():
        assert specs, env
        if env in ("ArmReach-v0", "ArmImpedance-v0"):
            assert any("_dr" in spec for spec in specs) and any("_dr" not in s for s in specs)
    # classical controllers on the agents' servo drives too, not only on the motors
    modes = {(e.env, e.env_kwargs.get("control_mode")) for e in study.entries}
    assert {("ArmReach-v0", "joint_position"), ("ArmReach-v0", "torque")} <= modes
    quick = load_study(ROBUSTNESS_YAML, quick=True)
    assert all(len(axis.levels) == 3 for axis in quick.axes)
    assert quick.episodes < study.episodes


def test_cells_share_the_nominal_level_and_agents_keep_their_control_mode(tmp_path):
    study = load_study(_config(tmp_path, TINY))
    rows = cells_of(study)
    # 3 policies x (1 nominal + 1 payload level + 1 delay level)
    assert len(rows) == 9
    assert sum(axis == "nominal" for _, _, axis, _ in rows) == 3
    for _, cell, _, _ in rows:
        if cell.policy.startswith("onnx:"):
            assert "control_mode" not in cell.env_kwargs  # the agent's own (ee_delta)
        else:
            assert cell.env_kwargs["control_mode"] == "torque"
    keys = [cell.key for _, cell, _, _ in rows]
    assert len(set(keys)) == len(keys)


@pytest.mark.parametrize(
    "key, value, match",
    [
        ("episodes", 0, r"episodes must be an integer"),
        ("episodes", True, r"episodes must be an integer"),
        ("episodes", "3", r"episodes must be an integer"),
        ("axes", {"a": {"field": "payload", "levels": [0, 1]}}, r"'payload' is not a perturbation"),
        ("axes", {"a": {"field": "payload_mass", "levels": [0, 100]}}, r"level 100"),
        ("axes", {"a": {"field": "action_delay", "levels": [0, 1.5]}}, r"integer levels"),
        ("axes", {"a": {"field": "payload_mass", "levels": [1]}}, r"at least 2"),
        ("axes", {"a": {"levels": [0, 1]}}, r"one of 'field'"),
        ("axes", {"a": {"field": "payload_mass", "levels": [0, float("nan")]}}, r"finite"),
        ("axes", [], r"axes must be a mapping"),
        ("colour", "blue", r"unknown key\(s\) \['colour'\]"),
    ],
)
def test_bad_configs_name_the_file_and_the_key(tmp_path, key, value, match):
    config = yaml.safe_load(TINY)
    config[key] = value
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump(config))
    with pytest.raises(ConfigError, match=match) as error:
        load_study(path)
    assert str(path) in str(error.value)


def test_bad_entries_are_refused(tmp_path):
    for entry, match in (
        ("{env: ArmNope-v0, policies: [osc]}", r"registered env id"),
        ("{env: ArmReach-v0, policies: [nope]}", r"classical policies"),
        ("{env: ArmReach-v0, agents: [model.onnx]}", r"policy specs"),
        ("{env: ArmReach-v0, env_kwargs: {perturbation: {}}, policies: [osc]}", r"study's to set"),
        ("{env: ArmReach-v0, env_kwargs: {control_mode: warp}, policies: [osc]}", r"env_kwargs"),
    ):
        text = TINY.split("entries:")[0] + f"entries:\n  - {entry}\n"
        with pytest.raises(ConfigError, match=match):
            load_study(_config(tmp_path, text))


@pytest.mark.slow
def test_results_are_identical_on_one_and_two_ray_workers_and_the_quick_study_runs(tmp_path):
    # the quick study (what CI runs) on 2 Ray workers, against the same cells in this process
    out = tmp_path / "ray2"
    assert main(["--quick", "--workers", "2", "--out", str(out)]) == 0
    on_ray = json.loads((out / "robustness.json").read_text())
    study = load_study(ROBUSTNESS_YAML, quick=True)
    rows = cells_of(study)
    in_process = run_cells([cell for _, cell, _, _ in rows], workers=1)
    from baselines.outputs import strict_json
    from baselines.robustness import study_results

    assert json.loads(strict_json(study_results(study, rows, in_process))) == on_ray
    assert (out / "robustness.md").read_text().startswith("# Robustness")
    for entry in on_ray["entries"]:
        assert (out / f"robustness_{entry['slug']}.png").stat().st_size > 10_000
    # the perturbations separate the contenders: some cell of the quick study fails
    rates = [
        level["metrics"]["success_rate"]
        for entry in on_ray["entries"]
        for axis in entry["axes"].values()
        for levels in axis["policies"].values()
        for level in levels
    ]
    assert max(rates) == 1.0 and min(rates) < 0.5


def test_a_failing_cell_is_recorded_and_the_sweep_goes_on(tmp_path, monkeypatch):
    import baselines.evaluate

    real = baselines.evaluate.evaluate

    def flaky(env_id, policy, **kwargs):
        if policy == "osc" and "perturbation" in kwargs["env_kwargs"]:
            raise RuntimeError("a cell that breaks")
        return real(env_id, policy, **kwargs)

    monkeypatch.setattr(baselines.evaluate, "evaluate", flaky)
    out = tmp_path / "out"
    config = _config(tmp_path, TINY.replace("episodes: 2", "episodes: 1"))
    assert main(["--config", str(config), "--workers", "1", "--out", str(out)]) == 1
    record = json.loads((out / "robustness.json").read_text())
    levels = record["entries"][0]["axes"]["payload"]["policies"]["osc"]
    assert "a cell that breaks" in levels[1]["error"]
    assert levels[0]["metrics"]["success_rate"] == 1.0  # the nominal cell ran
    text = (out / "robustness.md").read_text()
    assert "Cells that failed" in text and "a cell that breaks" in text


def test_every_output_file_is_checked_before_the_sweep(tmp_path, monkeypatch):
    import baselines.robustness as robustness

    def never(*args, **kwargs):
        raise AssertionError("the sweep ran before the outputs were checked")

    monkeypatch.setattr(robustness, "run_cells", never)
    out = tmp_path / "out"
    (out / "robustness.json").mkdir(parents=True)  # a folder where the JSON goes
    with pytest.raises(SystemExit) as exit_info:
        main(["--config", str(_config(tmp_path, TINY)), "--workers", "1", "--out", str(out)])
    assert exit_info.value.code == 2
