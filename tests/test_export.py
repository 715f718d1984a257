"""The ONNX export (baselines.rl.export) and its loader (baselines.rl.onnx_policy): equal actions,
no torch or unpickling when loading, and refusals of files that could run someone else's code.

Models here are built directly (untrained, weights redrawn so that actions span the action space,
PPO's get clipped and SAC's tanh is exercised) with VecNormalize statistics from random rollouts;
every shipped agent in data/agents/ (each directory holding a model.onnx) is checked too.
Equality: max |ONNX - SB3 deterministic action| < 1e-5 on 1000 observations from env rollouts
(and on the export's own check, 1000 observations sampled from the space with the normalised
entries drawn like the training data).
"""

from __future__ import annotations

import hashlib
import json
import pickle
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import onnx
import torch
from onnx import helper
from stable_baselines3 import PPO, SAC, HerReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecNormalize

import arm_envs  # noqa: F401
from baselines import load_policy
from baselines.evaluate import evaluate
from baselines.policy import ObservationError
from baselines.rl import export as export_module
from baselines.rl import onnx_policy
from baselines.rl.agents import GoalErrorPolicy, SB3Agent, load_agent, load_sb3
from baselines.rl.export import (
    ONNX_FILE,
    TOLERANCE,
    ExportError,
    compare_with_sb3,
    export_onnx,
    main,
)
from baselines.rl.onnx_policy import OnnxPolicy, load_onnx
from baselines.rl.training import train
from baselines.rundir import AgentLoadError

torch.set_num_threads(1)

ROOT = Path(__file__).resolve().parent.parent
AGENTS = ROOT / "data" / "agents"
#: every shipped agent with an export (globbed: agents are added and retrained)
SHIPPED = sorted(path.parent.name for path in AGENTS.glob(f"*/{ONNX_FILE}"))
EE_DELTA = {"control_mode": "ee_delta"}
#: max |difference| per case, printed at the end of the module (pytest -s) for the report
DIFFERENCES: dict[str, float] = {}


def _observations(env_id: str, env_kwargs: dict[str, Any], n: int = 1000, seed: int = 0) -> Any:
    """`n` observations from random-action episodes (restarted every 100 steps), as one batch."""
    env = gym.make(env_id, **env_kwargs)
    env.action_space.seed(seed)
    rows = []
    obs, _ = env.reset(seed=seed)
    for i in range(n):
        rows.append(obs)
        obs, *_ = env.step(env.action_space.sample())
        if i % 100 == 99:
            obs, _ = env.reset()
    env.close()
    if isinstance(rows[0], dict):
        return {key: np.stack([row[key] for row in rows]) for key in rows[0]}
    return np.stack(rows)


def _model(
    algo: str, env_id: str, policy: Any, normalize: dict[str, Any] | None, **kwargs: Any
) -> tuple[Any, VecNormalize | None]:
    """An SB3 model with redrawn weights and VecNormalize statistics from 300 random steps."""
    env_kwargs = EE_DELTA if env_id == "ArmReach-v0" else {}
    venv = make_vec_env(env_id, n_envs=2, seed=0, env_kwargs=env_kwargs)
    if normalize is not None:
        venv = VecNormalize(venv, **normalize)
        venv.reset()
        for _ in range(150):
            venv.step(np.stack([venv.action_space.sample() for _ in range(2)]))
    cls = {"ppo": PPO, "sac": SAC}[algo]
    model = cls(policy, venv, seed=0, device="cpu", **kwargs)
    torch.manual_seed(1)
    with torch.no_grad():
        for parameter in model.policy.parameters():
            parameter.normal_(0.0, 0.3)
    return model, venv if normalize is not None else None


def _case(
    algo: str, env_id: str, policy: Any, normalize: dict[str, Any] | None, **kwargs: Any
) -> tuple[str, Callable[[], tuple[Any, VecNormalize | None]]]:
    return env_id, lambda: _model(algo, env_id, policy, normalize, **kwargs)


#: name -> (env id, builder of the model and its statistics)
CASES = {
    # PPO, Dict observation, GoalErrorPolicy, VecNormalize on the `observation` key only
    "ppo_goal_error": _case(
        "ppo",
        "ArmReach-v0",
        GoalErrorPolicy,
        {"norm_obs_keys": ["observation"]},
        n_steps=64,
        policy_kwargs={"net_arch": [32, 32]},
    ),
    # SAC + HER, Dict observation, every key normalised
    "sac_her": _case(
        "sac",
        "ArmReach-v0",
        "MultiInputPolicy",
        {"norm_obs": True, "norm_reward": False},
        replay_buffer_class=HerReplayBuffer,
        buffer_size=1000,
        learning_starts=10,
        policy_kwargs={"net_arch": [32, 32]},
    ),
    "ppo_multi_input": _case(
        "ppo", "ArmReach-v0", "MultiInputPolicy", {}, n_steps=64, policy_kwargs={"net_arch": [16]}
    ),
    # PPO, Box observation, normalised
    "ppo_mlp_box": _case(
        "ppo", "ArmTrack-v0", "MlpPolicy", {}, n_steps=64, policy_kwargs={"net_arch": [16, 16]}
    ),
    "ppo_mlp_unnormalised": _case(
        "ppo", "ArmTrack-v0", "MlpPolicy", None, n_steps=64, policy_kwargs={"net_arch": [16]}
    ),
}


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    """Every case, saved as SB3 files (model.zip, vecnormalize.pkl) and exported beside them."""
    cases = {}
    for name, (env_id, build) in CASES.items():
        model, vecnormalize = build()
        directory = tmp_path_factory.mktemp(name)
        model.save(directory / "model.zip")
        if vecnormalize is not None:
            vecnormalize.save(str(directory / "vecnormalize.pkl"))
        digest = hashlib.sha256((directory / "model.zip").read_bytes()).hexdigest()
        env_kwargs = EE_DELTA if env_id == "ArmReach-v0" else {}
        report = export_onnx(
            model,
            vecnormalize,
            directory,
            source={"model_sha256": digest},
            env_id=env_id,
            env_kwargs=env_kwargs,
        )
        cases[name] = {
            "model": model,
            "vecnormalize": vecnormalize,
            "dir": directory,
            "report": report,
            "env_id": env_id,
            "env_kwargs": env_kwargs,
        }
    return cases


def _env(case: dict[str, Any]) -> gym.Env:
    return gym.make(case["env_id"], **case["env_kwargs"])


@pytest.fixture(scope="module", autouse=True)
def _report() -> Iterator[None]:
    yield
    if DIFFERENCES:
        print("\nmax |ONNX - SB3| per case:")
        for name, value in DIFFERENCES.items():
            print(f"  {name}: {value:.2e}")


# ------------------------------------------------------------------------------- equality
@pytest.mark.parametrize("name", list(CASES))
def test_onnx_actions_equal_the_sb3_deterministic_actions(exported: dict, name: str) -> None:
    case = exported[name]
    policy = load_onnx(case["dir"], _env(case))
    assert isinstance(policy, OnnxPolicy) and policy.algo == name.split("_")[0]
    observations = _observations(case["env_id"], case["env_kwargs"])
    difference = compare_with_sb3(policy, case["model"], case["vecnormalize"], observations)
    actions, _ = policy.predict(observations)
    assert actions.dtype == np.float32 and actions.shape == (1000, *policy.action_space.shape)
    assert difference < TOLERANCE
    report = case["report"]
    assert report.n_checked == 1000 and report.max_abs_diff < TOLERANCE  # the export's own check
    if name.startswith("ppo"):
        assert np.any(np.abs(actions) == 1.0)  # the clipping to the bounds was exercised
    else:
        assert 0.05 < np.mean(np.abs(actions)) < 0.95  # tanh neither linear nor saturated
    DIFFERENCES[name] = difference


@pytest.mark.parametrize("activation", [torch.nn.ReLU, torch.nn.GELU, torch.nn.Softplus])
def test_any_activation_exports_exactly(activation: type[torch.nn.Module], tmp_path: Path) -> None:
    """The graph is traced from torch, so the network's layers need no list of their own."""
    model, vecnormalize = _model(
        "ppo",
        "ArmTrack-v0",
        "MlpPolicy",
        {},
        n_steps=64,
        policy_kwargs={"net_arch": [16, 16], "activation_fn": activation},
    )
    export_onnx(model, vecnormalize, tmp_path, env_id="ArmTrack-v0", env_kwargs={}, check=0)
    policy = load_onnx(tmp_path, gym.make("ArmTrack-v0"))
    observations = _observations("ArmTrack-v0", {}, n=200)
    assert compare_with_sb3(policy, model, vecnormalize, observations) < TOLERANCE


def test_unsupported_models_are_refused_by_name(tmp_path: Path) -> None:
    model, vecnormalize = _model("ppo", "ArmTrack-v0", "MlpPolicy", {}, n_steps=64, use_sde=True)
    with pytest.raises(ExportError, match="gSDE"):
        export_onnx(model, vecnormalize, tmp_path, env_id="ArmTrack-v0", env_kwargs={})
    assert not (tmp_path / ONNX_FILE).exists()


def test_the_export_is_deterministic_and_carries_its_metadata(exported: dict) -> None:
    case = exported["ppo_goal_error"]
    again = case["dir"] / "again.onnx"
    export_onnx(
        case["model"],
        case["vecnormalize"],
        again,
        source={"model_sha256": "0" * 64},
        env_id=case["env_id"],
        env_kwargs=case["env_kwargs"],
        check=0,
    )
    first = onnx.load(case["dir"] / ONNX_FILE)
    second = onnx.load(again)
    assert first.graph == second.graph  # the same weights give the same graph, byte for byte
    meta = {prop.key: prop.value for prop in first.metadata_props}
    assert meta["arm_envs.algo"] == "ppo" and meta["arm_envs.control_mode"] == "ee_delta"
    assert json.loads(meta["arm_envs.normalization"])["keys"] == ["observation"]
    assert [i.name for i in first.graph.input] == ["achieved_goal", "desired_goal", "observation"]
    # no provenance of the exporting machine (stack traces with its paths) in the file
    assert not any(node.metadata_props for node in first.graph.node)


def test_every_shipped_agent_is_checked() -> None:
    """The glob finds the agents this project ships (more may come), and each agent directory
    with a model.zip has its export."""
    assert {"ArmReach-v0_ppo", "ArmReach-v0_sac", "ArmReach-v0_ppo_torque"} <= set(SHIPPED)
    without = [
        path.parent.name
        for path in AGENTS.glob("*/model.zip")
        if not (path.parent / ONNX_FILE).is_file()
    ]
    assert not without, f"export them: python -m baselines.rl.export data/agents/NAME ({without})"


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_agents_load_from_onnx_and_equal_their_sb3_model(name: str) -> None:
    path = AGENTS / name
    run = json.loads((path / "run.json").read_text())
    env = gym.make(run["env_id"], **run["env_kwargs"])
    policy = load_policy(f"{run['algo']}:{path}", env)
    assert isinstance(policy, OnnxPolicy)  # the directory prefers the ONNX export
    digest = hashlib.sha256((path / "model.zip").read_bytes()).hexdigest()
    assert policy.metadata["source"]["model_sha256"] == digest  # exported from the model beside it
    model, vecnormalize, _, _ = load_sb3(run["algo"], path)
    observations = _observations(run["env_id"], run["env_kwargs"])
    difference = compare_with_sb3(policy, model, vecnormalize, observations)
    assert difference < TOLERANCE
    DIFFERENCES[f"shipped {name}"] = difference


# ------------------------------------------------------------------------- the interface
def test_batched_and_unbatched_prediction(exported: dict) -> None:
    case = exported["ppo_goal_error"]
    env = _env(case)
    policy = load_onnx(case["dir"], env)
    obs, _ = env.reset(seed=0)
    action, state = policy.predict(obs, deterministic=True)
    assert action.shape == (3,) and state is None and env.action_space.contains(action)
    again, _ = policy.predict(obs, episode_start=np.ones(1, dtype=bool))
    np.testing.assert_array_equal(action, again)
    batch = {key: np.stack([value] * 4) for key, value in obs.items()}
    actions, _ = policy.predict(batch, state=None, episode_start=np.ones(4, dtype=bool))
    assert actions.shape == (4, 3)
    np.testing.assert_array_equal(actions[0], action)
    sb3, _ = case["model"].predict(case["vecnormalize"].normalize_obs(obs), deterministic=True)
    np.testing.assert_allclose(action, sb3, atol=TOLERANCE)
    float32 = {key: value.astype(np.float32) for key, value in obs.items()}  # cast, not refused
    np.testing.assert_allclose(policy.predict(float32)[0], action, atol=1e-5)
    with pytest.raises(ValueError, match="one entry per observation row"):
        policy.predict(batch, episode_start=np.ones(3, dtype=bool))
    with pytest.raises(ValueError, match="deterministic action only"):
        policy.predict(obs, deterministic=False)
    with pytest.raises(ObservationError, match="shape"):
        policy.predict({**obs, "observation": obs["observation"][:5]})
    env.step(action)


def test_onnx_agent_runs_in_sb3_evaluate_policy(exported: dict) -> None:
    case = exported["sac_her"]
    venv = make_vec_env("ArmReach-v0", n_envs=2, seed=0, env_kwargs=EE_DELTA)
    policy = load_policy(f"onnx:{case['dir']}", _env(case))
    assert isinstance(policy, OnnxPolicy)
    rewards, lengths = evaluate_policy(policy, venv, n_eval_episodes=2, return_episode_rewards=True)
    assert len(rewards) == 2 and lengths == [150, 150] and all(np.isfinite(rewards))
    venv.close()


@pytest.mark.parametrize("algo", ["ppo", "onnx"])
def test_onnx_agent_runs_in_baselines_evaluate(exported: dict, algo: str) -> None:
    case = exported["ppo_goal_error"]
    result = evaluate("ArmReach-v0", f"{algo}:{case['dir']}", episodes=1, env_kwargs=EE_DELTA)
    assert 0.0 <= result["metrics"]["success_rate"] <= 1.0
    assert np.isfinite(result["metrics"]["final_distance_mean"])


# ------------------------------------------------------------------------ loading rules
def test_load_agent_prefers_the_export_and_a_zip_is_loaded_with_sb3(exported: dict) -> None:
    case = exported["ppo_goal_error"]
    env = _env(case)
    assert isinstance(load_agent("ppo", case["dir"], env), OnnxPolicy)
    assert isinstance(load_agent("ppo", case["dir"] / ONNX_FILE, env), OnnxPolicy)
    assert isinstance(load_agent("onnx", case["dir"], env), OnnxPolicy)
    assert isinstance(load_policy(f"onnx:{case['dir'] / ONNX_FILE}", env), OnnxPolicy)
    assert isinstance(load_agent("ppo", case["dir"] / "model.zip", env), SB3Agent)
    with pytest.raises(AgentLoadError, match="holds a PPO actor, not SAC; use ppo:"):
        load_agent("sac", case["dir"], env)


def test_onnx_only_refuses_the_sb3_files(exported: dict, tmp_path: Path) -> None:
    case = exported["ppo_goal_error"]
    (tmp_path / "model.zip").write_bytes((case["dir"] / "model.zip").read_bytes())
    with pytest.raises(FileNotFoundError, match=r"model\.onnx \(the directory holds no"):
        load_policy(f"onnx:{tmp_path}", _env(case))
    with pytest.raises(FileNotFoundError, match="nowhere"):
        load_policy(f"onnx:{tmp_path / 'nowhere'}", _env(case))


def test_the_old_exported_spec_is_an_error_pointing_at_onnx(exported: dict) -> None:
    with pytest.raises(ValueError, match=r"replaced by ONNX: load model.onnx with onnx:PATH"):
        load_policy(f"exported:{exported['ppo_goal_error']['dir']}", _env(exported["sac_her"]))


def test_an_export_older_than_the_model_beside_it_is_an_error(
    exported: dict, tmp_path: Path
) -> None:
    case = exported["ppo_goal_error"]
    for name in (ONNX_FILE, "vecnormalize.pkl"):
        (tmp_path / name).write_bytes((case["dir"] / name).read_bytes())
    (tmp_path / "model.zip").write_bytes(
        (exported["ppo_multi_input"]["dir"] / "model.zip").read_bytes()
    )
    with pytest.raises(AgentLoadError, match=r"exported from another model than .*re-export"):
        load_agent("ppo", tmp_path, _env(case))
    assert isinstance(load_agent("ppo", tmp_path / ONNX_FILE, _env(case)), OnnxPolicy)


def test_loading_never_unpickles(exported: dict, monkeypatch: pytest.MonkeyPatch) -> None:
    """pickle, cloudpickle and torch.load raise, and an audit hook fails on any class an
    unpickler looks up: loading and acting still work."""
    import cloudpickle

    def forbidden(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("unpickling during load_onnx")

    active = [False]

    def audit(event: str, args: tuple) -> None:
        if active[0] and event == "pickle.find_class":
            raise AssertionError(f"unpickler looked up {args}")

    sys.addaudithook(audit)  # stays installed (audit hooks cannot be removed); inert when inactive
    case = exported["sac_her"]
    env = _env(case)
    obs, _ = env.reset(seed=0)
    with monkeypatch.context() as patch:
        for module, name in (
            (pickle, "load"),
            (pickle, "loads"),
            (pickle, "Unpickler"),
            (cloudpickle, "loads"),
            (cloudpickle, "load"),
            (torch, "load"),
        ):
            patch.setattr(module, name, forbidden)
        active[0] = True
        try:
            policy = load_onnx(case["dir"], env)
            action, _ = policy.predict(obs)
            via_spec = load_policy(f"sac:{case['dir']}", env)
            np.testing.assert_array_equal(via_spec.predict(obs)[0], action)
            shipped = load_policy(
                f"ppo:{AGENTS / 'ArmReach-v0_ppo'}", _env(exported["ppo_goal_error"])
            )
            assert isinstance(shipped, OnnxPolicy)
        finally:
            active[0] = False
    # the hook does catch unpickling: the SB3 statistics file is a pickle
    active[0] = True
    try:
        with pytest.raises(AssertionError, match="unpickler looked up"):
            pickle.loads((case["dir"] / "vecnormalize.pkl").read_bytes())
    finally:
        active[0] = False


@pytest.mark.parametrize("spec", ["onnx", "load_onnx"])
def test_the_loader_imports_neither_torch_nor_sb3(spec: str) -> None:
    """In a fresh process: load a shipped agent, act for an episode, and look at sys.modules."""
    load = (
        f"load_policy('onnx:{AGENTS / 'ArmReach-v0_ppo'}', env)"
        if spec == "onnx"
        else f"load_onnx({str(AGENTS / 'ArmReach-v0_ppo')!r}, env)"
    )
    code = (
        "import sys, gymnasium as gym, arm_envs\n"
        "from baselines import load_policy\n"
        "from baselines.rl.onnx_policy import load_onnx\n"
        "env = gym.make('ArmReach-v0', control_mode='ee_delta')\n"
        f"policy = {load}\n"
        "obs, _ = env.reset(seed=0)\n"
        "for _ in range(150):\n"
        "    obs, _, _, _, info = env.step(policy.predict(obs)[0])\n"
        "heavy = sorted(m for m in ('torch', 'stable_baselines3') if m in sys.modules)\n"
        "print(heavy, info['is_success'])\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["[]", "True"]


# ------------------------------------------------------------------- crafted, refused files
def _custom_operator(model: onnx.ModelProto) -> None:
    model.opset_import.append(helper.make_opsetid("com.example", 1))
    node = model.graph.node[0]
    node.domain, node.op_type = "com.example", "RunMyCode"


def _custom_opset_only(model: onnx.ModelProto) -> None:
    model.opset_import.append(helper.make_opsetid("ai.onnx.contrib", 1))


def _contrib_operator(model: onnx.ModelProto) -> None:
    """onnxruntime's own contrib domain: built in, but not the standard's, so refused too."""
    model.opset_import.append(helper.make_opsetid("com.microsoft", 1))
    model.graph.node[0].domain = "com.microsoft"


def _external_data(model: onnx.ModelProto) -> None:
    tensor = model.graph.initializer[0]
    tensor.ClearField("raw_data")
    del tensor.float_data[:]
    tensor.data_location = onnx.TensorProto.EXTERNAL
    tensor.external_data.add(key="location", value="../../../etc/passwd")


def _local_function(model: onnx.ModelProto) -> None:
    identity = helper.make_node("Identity", ["x"], ["y"])
    model.functions.append(
        helper.make_function("com.example", "Helper", ["x"], ["y"], [identity], [])
    )


def _training_info(model: onnx.ModelProto) -> None:
    model.training_info.add()


def _unknown_standard_operator(model: onnx.ModelProto) -> None:
    model.graph.node[0].op_type = "NoSuchOperator"


def _set_metadata(key: str, value: str | None) -> Callable[[onnx.ModelProto], None]:
    def edit(model: onnx.ModelProto) -> None:
        props = {prop.key: prop.value for prop in model.metadata_props}
        if value is None:
            props.pop(key)
        else:
            props[key] = value
        del model.metadata_props[:]
        for k, v in props.items():
            model.metadata_props.add(key=k, value=v)

    return edit


def _rename_input(model: onnx.ModelProto) -> None:
    old = model.graph.input[0].name
    model.graph.input[0].name = "goal"
    for node in model.graph.node:
        for i, name in enumerate(node.input):
            if name == old:
                node.input[i] = "goal"


TAMPERING: dict[str, tuple[Callable[[onnx.ModelProto], None], str]] = {
    # name: (change to the exported model, what the error says)
    "custom operator": (
        _custom_operator,
        r"operator com\.example\.RunMyCode, outside the standard",
    ),
    "custom operator set": (_custom_opset_only, r"imports the operator set 'ai\.onnx\.contrib'"),
    "onnxruntime contrib operator": (_contrib_operator, r"operator com\.microsoft\.\w+, outside"),
    "external data": (
        _external_data,
        r"initializer .* is stored outside the file \(external data, location "
        r"'\.\./\.\./\.\./etc/passwd'\)",
    ),
    "local function": (_local_function, r"defines local functions \['com\.example\.Helper'\]"),
    "training graph": (_training_info, r"holds a training graph"),
    "invalid graph": (_unknown_standard_operator, r"not a valid ONNX model \(.*NoSuchOperator"),
    "no metadata": (
        lambda model: model.ClearField("metadata_props"),
        r"has no arm_envs\.\* metadata",
    ),
    "missing metadata": (
        _set_metadata("arm_envs.action", None),
        r"missing metadata key\(s\) \['arm_envs\.action'\]",
    ),
    "unknown metadata": (
        _set_metadata("arm_envs.payload", "x"),
        r"unknown metadata key\(s\) \['arm_envs\.payload'\]",
    ),
    "wrong version": (
        _set_metadata("arm_envs.format_version", "2"),
        r"arm_envs\.format_version: this loader reads 1, got '2'",
    ),
    "unknown algorithm": (
        _set_metadata("arm_envs.algo", "dqn"),
        r"arm_envs\.algo: unknown value 'dqn'; valid: \['ppo', 'sac'\]",
    ),
    "metadata not JSON": (
        _set_metadata("arm_envs.action", "{shape: 3"),
        r"metadata arm_envs\.action: not valid JSON",
    ),
    "NaN in the metadata": (
        _set_metadata("arm_envs.action", '{"shape": [3], "low": [NaN, 0, 0], "high": [1, 1, 1]}'),
        r"metadata arm_envs\.action: not valid JSON \(NaN is not valid JSON",
    ),
    "inputs that are not the observation keys": (
        _rename_input,
        r"the graph's inputs are \['desired_goal', 'goal', 'observation'\], but "
        r"arm_envs\.observation describes",
    ),
}


@pytest.mark.parametrize("name", list(TAMPERING))
def test_crafted_files_are_refused_naming_the_file_and_the_reason(
    name: str, exported: dict, tmp_path: Path
) -> None:
    change, message = TAMPERING[name]
    model = onnx.load(exported["ppo_goal_error"]["dir"] / ONNX_FILE)
    change(model)
    path = tmp_path / ONNX_FILE
    path.write_bytes(model.SerializeToString())
    with pytest.raises(AgentLoadError, match=rf"{path}: .*{message}"):
        load_onnx(tmp_path, _env(exported["ppo_goal_error"]))


def test_files_that_are_not_onnx_are_refused(
    exported: dict, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "model.onnx"
    good = (exported["ppo_goal_error"]["dir"] / ONNX_FILE).read_bytes()
    env = _env(exported["ppo_goal_error"])
    for garbage in (b"\x80\x04not protobuf\xff" * 10, good[: len(good) // 2]):
        path.write_bytes(garbage)
        with pytest.raises(AgentLoadError, match=rf"{path}: not an ONNX model"):
            load_onnx(path, env)
    path.write_bytes(good)
    monkeypatch.setattr(onnx_policy, "MAX_BYTES", 1000)
    with pytest.raises(AgentLoadError, match=rf"{path}: \d+ bytes, larger than this loader reads"):
        load_onnx(path, env)


def test_spaces_that_do_not_fit_the_env_are_errors_naming_the_field(
    exported: dict, tmp_path: Path
) -> None:
    path = exported["ppo_goal_error"]["dir"] / ONNX_FILE
    with pytest.raises(AgentLoadError, match=rf"{path}: exported for control_mode 'ee_delta'"):
        load_onnx(path, gym.make("ArmReach-v0", control_mode="torque"))
    # the spaces alone do not tell torque from joint_position: 7 numbers each
    with pytest.raises(AgentLoadError, match=r"'torque', but the env runs 'joint_position'"):
        load_onnx(
            exported["ppo_mlp_box"]["dir"], gym.make("ArmTrack-v0", control_mode="joint_position")
        )
    # (a file claiming the env's mode: its action space still has to fit)
    sac = _edited(exported["sac_her"]["dir"] / ONNX_FILE, tmp_path, control_mode="torque")
    with pytest.raises(AgentLoadError, match=r"action shape \[3\] does not match .*\(7,\)"):
        load_onnx(sac, gym.make("ArmReach-v0", control_mode="torque"))
    with pytest.raises(AgentLoadError, match=r"a Dict observation .* but the env's is Box"):
        load_onnx(path, gym.make("ArmTrack-v0"))
    bounds = np.full(3, 2.0, np.float32)
    rescaled = gym.wrappers.RescaleAction(gym.make("ArmReach-v0", **EE_DELTA), -bounds, bounds)
    with pytest.raises(AgentLoadError, match=r"action low \[-1.0, -1.0, -1.0\] does not match"):
        load_onnx(path, rescaled)
    box = exported["ppo_mlp_box"]["dir"]
    with pytest.raises(AgentLoadError, match=rf"{box / ONNX_FILE}: observation shapes"):
        load_onnx(box, gym.make("ArmImpedance-v0"))


def _edited(source: Path, directory: Path, **changes: str | None) -> Path:
    """A copy of the export at `source` in `directory`, with metadata entries changed (None:
    removed); keys without the arm_envs. prefix."""
    model = onnx.load(source)
    for key, value in changes.items():
        _set_metadata(f"arm_envs.{key}", value)(model)
    path = directory / ONNX_FILE
    directory.mkdir(parents=True, exist_ok=True)
    path.write_bytes(model.SerializeToString())
    return path


def test_a_file_without_a_control_mode_is_refused_for_an_env_with_one(
    exported: dict, tmp_path: Path
) -> None:
    """torque, torque_gravcomp, joint_position and joint_delta share the 7-D [-1, 1] space."""
    box = exported["ppo_mlp_box"]["dir"] / ONNX_FILE  # (torque on ArmTrack-v0)
    no_mode = _edited(box, tmp_path, control_mode=None)
    for mode in ("torque", "torque_gravcomp", "joint_position", "joint_delta"):
        env = gym.make("ArmTrack-v0", control_mode=mode)
        assert env.action_space == gym.make("ArmTrack-v0").action_space  # (why it is refused)
        with pytest.raises(
            AgentLoadError, match=rf"{no_mode}: records no arm_envs\.control_mode, .*\('{mode}'"
        ):
            load_onnx(no_mode, env)
    assert load_onnx(no_mode).action_space.shape == (7,)  # without an env: the file's spaces


def test_the_env_id_and_the_action_scaling_kwargs_must_match(
    exported: dict, tmp_path: Path
) -> None:
    box = exported["ppo_mlp_box"]["dir"] / ONNX_FILE
    other = _edited(box, tmp_path / "other", env_id="ArmImpedance-v0")
    with pytest.raises(AgentLoadError, match=r"exported for ArmImpedance-v0, but the env is Arm"):
        load_onnx(other, gym.make("ArmTrack-v0"))
    assert isinstance(load_onnx(box, gym.make("arm_envs:ArmTrack-v0")), OnnxPolicy)
    # ee_delta, trained with the default ee_max_step (unrecorded): a larger step is refused
    reach = exported["ppo_goal_error"]["dir"] / ONNX_FILE
    wider = gym.make("ArmReach-v0", control_mode="ee_delta", ee_max_step=0.05)
    with pytest.raises(
        AgentLoadError,
        match=r"exported for ee_max_step=0.02 \(the registered default, unrecorded\), but the "
        r"env has ee_max_step=0.05",
    ):
        load_onnx(reach, wider)
    # an action held for another time (frame_skip physics steps) is another motion too
    with pytest.raises(AgentLoadError, match=r"exported for frame_skip=10 .*env has frame_skip=5"):
        load_onnx(reach, gym.make("ArmReach-v0", control_mode="ee_delta", frame_skip=5))
    # what is not an ee_delta action's scale does not matter to it
    assert isinstance(
        load_onnx(reach, gym.make("ArmReach-v0", control_mode="ee_delta", joint_max_step=0.1)),
        OnnxPolicy,
    )
    recorded = _edited(
        reach,
        tmp_path / "recorded",
        env_kwargs=json.dumps({"control_mode": "ee_delta", "ee_max_step": 0.05, "kp": 300}),
    )
    with pytest.raises(AgentLoadError, match=r"ee_max_step=0.05 \(recorded\), but .*0.02"):
        load_onnx(recorded, gym.make("ArmReach-v0", control_mode="ee_delta", kp=300.0))
    with pytest.raises(AgentLoadError, match=r"kp=300 \(recorded\), but the env has kp=None"):
        load_onnx(recorded, wider)
    both = gym.make("ArmReach-v0", control_mode="ee_delta", ee_max_step=0.05, kp=[300.0] * 7)
    assert isinstance(load_onnx(recorded, both), OnnxPolicy)


def test_the_export_records_a_control_mode_or_refuses(exported: dict, tmp_path: Path) -> None:
    case = exported["sac_her"]
    model, vecnormalize = case["model"], case["vecnormalize"]
    with pytest.raises(ExportError, match=r"without the env id .*\(--env and --env-kwargs\)"):
        export_onnx(model, vecnormalize, tmp_path, check=0)
    # an env that cannot be made here: the run's env_kwargs' control mode is recorded
    report = export_onnx(
        model, vecnormalize, tmp_path, env_id="Elsewhere-v0", env_kwargs=EE_DELTA, check=0
    )
    assert load_onnx(report.path).metadata["control_mode"] == "ee_delta"
    with pytest.raises(ExportError, match=r"cannot record the control mode: gym.make\('Else"):
        export_onnx(model, vecnormalize, tmp_path, env_id="Elsewhere-v0", env_kwargs={}, check=0)
    # the env the kwargs describe must be the model's: ArmReach-v0 defaults to torque (7-D)
    with pytest.raises(ExportError, match=r"the model does not fit ArmReach-v0 with env_kwargs"):
        export_onnx(model, vecnormalize, tmp_path, env_id="ArmReach-v0", env_kwargs={}, check=0)


@pytest.mark.parametrize("failure", ["disagrees", "check raises", "loader refuses"])
def test_a_failed_export_leaves_the_existing_file_as_it_was(
    failure: str, exported: dict, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    case = exported["ppo_goal_error"]
    good = (case["dir"] / ONNX_FILE).read_bytes()
    (tmp_path / ONNX_FILE).write_bytes(good)
    if failure == "disagrees":
        monkeypatch.setattr(export_module, "compare_with_sb3", lambda *args: 1.0)
        expected: tuple[type[Exception], str] = (ExportError, "nothing was written")
    elif failure == "check raises":

        def broken(*args: Any) -> float:
            raise RuntimeError("onnxruntime fell over")

        monkeypatch.setattr(export_module, "compare_with_sb3", broken)
        expected = (RuntimeError, "fell over")
    else:
        monkeypatch.setattr(onnx_policy, "MAX_BYTES", 100)
        expected = (ExportError, "fails its own loader, nothing was written: .*larger than")
    with pytest.raises(expected[0], match=expected[1]):
        export_onnx(
            case["model"],
            case["vecnormalize"],
            tmp_path,
            env_id=case["env_id"],
            env_kwargs=case["env_kwargs"],
        )
    assert (tmp_path / ONNX_FILE).read_bytes() == good
    assert sorted(path.name for path in tmp_path.iterdir()) == [ONNX_FILE]  # no temporary left


def test_without_an_env_the_spaces_come_from_the_file(exported: dict) -> None:
    policy = load_onnx(exported["sac_her"]["dir"])
    assert isinstance(policy.observation_space, gym.spaces.Dict)
    assert policy.action_space.shape == (3,)
    obs = policy.observation_space.sample()
    assert policy.predict(obs)[0].shape == (3,)


# --------------------------------------------------------------------------- the CLIs
SMALL_PPO = """
ArmReach-v0:
  env_kwargs: {control_mode: ee_delta}
  n_envs: 2
  n_timesteps: 256
  policy: baselines.rl.agents.GoalErrorPolicy
  normalize: "dict(norm_obs_keys=['observation'])"
  n_steps: 64
  batch_size: 64
  n_epochs: 1
  policy_kwargs: "dict(net_arch=[8])"
"""


@pytest.mark.slow
def test_export_cli_and_train_export(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = tmp_path / "ppo.yml"
    config.write_text(SMALL_PPO)
    run = tmp_path / "run"
    quiet = {"progress_bar": False, "verbose": 0, "eval_episodes": 1}
    train("ppo", "ArmReach-v0", config=config, out=run, timesteps=128, **quiet)
    assert not (run / ONNX_FILE).exists()  # only on request
    assert isinstance(load_agent("ppo", run, gym.make("ArmReach-v0", **EE_DELTA)), SB3Agent)

    out = tmp_path / "shared"
    assert main([str(run), str(out)]) == 0
    printed = capsys.readouterr().out
    assert "differ from the SB3 model's by at most" in printed and f"onnx:{out}" in printed
    assert sorted(path.name for path in out.iterdir()) == [ONNX_FILE, "run.json"]
    result = evaluate("ArmReach-v0", f"onnx:{out}", episodes=1)  # env kwargs from run.json
    assert result["env_kwargs"] == EE_DELTA
    policy = load_onnx(out)
    assert policy.metadata["source"]["num_timesteps"] == 128
    assert policy.metadata["env_kwargs"] == EE_DELTA
    assert main([str(tmp_path / "missing"), str(out)]) == 2
    assert "not found" in capsys.readouterr().err

    # without OUT_DIR: beside the model
    assert main([str(run)]) == 0
    assert (run / ONNX_FILE).is_file()
    (run / ONNX_FILE).unlink()

    # --export, then --resume: the export follows the newest model.zip
    train("ppo", "ArmReach-v0", out=run, resume=True, timesteps=256, export=True, **quiet)
    policy = load_agent("ppo", run, gym.make("ArmReach-v0", **EE_DELTA))
    assert isinstance(policy, OnnxPolicy)
    assert policy.metadata["source"]["num_timesteps"] == 256
    assert (
        policy.metadata["source"]["model_sha256"]
        == hashlib.sha256((run / "model.zip").read_bytes()).hexdigest()
    )


@pytest.mark.slow
def test_a_failed_export_at_the_end_of_training_leaves_run_json_complete(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import baselines.rl.training as training
    from baselines.rl.zoo_config import config_record

    config = tmp_path / "ppo.yml"
    config.write_text(SMALL_PPO)
    run = tmp_path / "run"

    def failing(*args: Any) -> Any:
        raise ExportError("the export failed")

    monkeypatch.setattr(training, "export_trained", failing)
    quiet = {"progress_bar": False, "verbose": 0, "eval_episodes": 1}
    with pytest.raises(ExportError, match="the export failed"):
        train("ppo", "ArmReach-v0", config=config, out=run, timesteps=128, export=True, **quiet)
    record = json.loads((run / "run.json").read_text())
    assert record["num_timesteps"] == 128 and record["final_eval"]["steps"] == 128
    assert record["config"] == config_record(config) == str(config.resolve())  # (outside the repo)
    assert (run / "learning_curve.png").is_file() and not (run / ONNX_FILE).exists()
    # the CLI exports it then, the env given explicitly (as for a model trained elsewhere)
    kwargs = json.dumps(EE_DELTA)
    assert main([str(run), "--env", "ArmReach-v0", "--env-kwargs", kwargs, "--check", "100"]) == 0
    assert load_onnx(run).metadata["control_mode"] == "ee_delta"
    assert main([str(run), "--env-kwargs", "[1]"]) == 2
    assert "must be a JSON object" in capsys.readouterr().err
