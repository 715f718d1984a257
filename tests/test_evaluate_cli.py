"""The evaluation CLI and the reachability analysis: outputs, JSON, plots, errors."""

import json

import numpy as np
import pytest

from baselines import evaluate as evaluate_cli
from baselines import reach_analysis


@pytest.mark.slow
def test_evaluate_cli_writes_json_and_plots(tmp_path, capsys):
    out = tmp_path / "result.json"
    plots = tmp_path / "plots"
    code = evaluate_cli.main(
        [
            "--env",
            "ArmReach-v0",
            "--policy",
            "ik",
            "--episodes",
            "3",
            "--seed",
            "5",
            "--json",
            str(out),
            "--plot",
            str(plots),
            "--env-kwargs",
            '{"control_mode": "torque"}',
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "| ik |" in printed and "success_rate" in printed
    result = json.loads(out.read_text())
    assert result["env"] == "ArmReach-v0" and result["policy"] == "ik"
    assert result["episodes"] == 3 and result["seed"] == 5
    for key in (
        "success_rate",
        "success_rate_at_1cm",
        "success_rate_at_1mm",
        "joint_velocity_violation_rate",
        "joint_limit_violation_rate",
        "torque_saturation_rate",
        "episodes_with_violation_rate",
        "peak_joint_speed_ratio_max",
        "safety_stop_rate",
        "final_distance_mean",
        "final_distance_p95",
        "time_to_success_mean",
        "torque_rms_nm_mean",
        "peak_joint_velocity_max",
        "predict_us_median",
    ):
        assert key in result["metrics"]
    from PIL import Image

    for name in ("joint_positions", "joint_velocities", "ee_position", "ee_velocity"):
        path = plots / f"{name}.png"
        assert path.stat().st_size > 20_000
        pixels = np.asarray(Image.open(path).convert("L"), dtype=float)
        assert pixels.std() > 10  # lines and labels, not a blank canvas
    assert not (plots / "contact_force.png").exists()  # reaching has no contact forces
    for key in ("peak_contact_force_max", "tilt_at_contact_deg_mean"):
        assert key not in result["metrics"]


@pytest.mark.slow
def test_evaluate_impedance_contact_metrics_and_force_plot(tmp_path, capsys):
    out = tmp_path / "result.json"
    plots = tmp_path / "plots"
    code = evaluate_cli.main(
        [
            "--env",
            "ArmImpedance-v0",
            "--policy",
            "impedance",
            "--episodes",
            "2",
            "--json",
            str(out),
            "--plot",
            str(plots),
        ]
    )
    assert code == 0
    assert "peak_contact_force_final_substep_max" in capsys.readouterr().out
    metrics = json.loads(out.read_text())["metrics"]
    # the peak over every substep is at least the peak over the steps' final substeps
    assert metrics["peak_contact_force_max"] >= metrics["peak_contact_force_final_substep_max"]
    assert metrics["peak_contact_force_final_substep_max"] > 1.0  # the episode presses
    assert 0.0 <= metrics["tilt_at_contact_deg_mean"] <= metrics["tilt_at_contact_deg_max"] < 90
    for key in ("success_rate_at_1cm", "torque_saturation_rate", "position_error_rms_mean"):
        assert metrics[key] >= 0.0
    from PIL import Image

    path = plots / "contact_force.png"
    assert path.stat().st_size > 20_000
    assert np.asarray(Image.open(path).convert("L"), dtype=float).std() > 10


def test_evaluate_cli_errors(capsys):
    assert evaluate_cli.main(["--policy", "pid", "--episodes", "1"]) == 2
    assert "unknown policy 'pid'" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="--env-kwargs must be a JSON object"):
        evaluate_cli.main(["--policy", "ik", "--env-kwargs", "control_mode=torque"])


def test_reach_analysis_on_the_shipped_targets(tmp_path):
    out = tmp_path / "reach.json"
    assert reach_analysis.main(["data/desired_end_effector_positions.npy", "--json", str(out)]) == 0
    records = json.loads(out.read_text())
    assert len(records) == 10
    assert [r["reachable"] for r in records] == [True] * 6 + [False] * 4
    reasons = [r["reason"] for r in records[6:]]
    assert "beyond the arm's reach" in reasons[0] and "below the floor" in reasons[1]
    assert reasons[2].startswith("inside the base") and "beyond the arm's reach" in reasons[3]
    for record in records[:6]:
        assert record["residual"] <= 1e-4
        assert record["nullspace"]["posture_distance"] < record["plain"]["posture_distance"]
        assert record["plain"]["iterations"] < 50
    assert records[6]["residual"] == pytest.approx(1.507 - 0.956, abs=0.01)


def test_reach_analysis_any_n_by_3(tmp_path):
    path = tmp_path / "two.npy"
    np.save(path, np.array([[0.5, 0.0, 0.5], [0.0, 0.0, 3.0]]))
    records = reach_analysis.analyse(reach_analysis.load_targets(path))
    assert [r["reachable"] for r in records] == [True, False]


@pytest.mark.parametrize(
    ("array", "message"),
    [
        (np.zeros((4, 2)), r"expected an N x 3 array of positions, got shape \(4, 2\)"),
        (np.array([[0.5, np.nan, 0.2]]), r"rows \[0\] are not finite"),
    ],
)
def test_reach_analysis_bad_files(tmp_path, array, message):
    path = tmp_path / "bad.npy"
    np.save(path, array)
    with pytest.raises(ValueError, match=message):
        reach_analysis.load_targets(path)
    with pytest.raises(FileNotFoundError, match="targets file not found"):
        reach_analysis.load_targets(tmp_path / "missing.npy")
