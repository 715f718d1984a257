"""The weights-only export (baselines.rl.export): equal actions, no unpickling, strict files.

Models here are built directly (untrained, weights redrawn so that actions span the action space,
PPO's get clipped and SAC's tanh is exercised) with VecNormalize statistics from random rollouts;
the shipped agents in data/agents/ are checked too. Equality is measured on a few hundred
observations from env rollouts: max |exported - SB3 deterministic action| < 1e-5.
"""

from __future__ import annotations

import hashlib
import io
import json
import pickle
import subprocess
import sys
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch
from stable_baselines3 import PPO, SAC, HerReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecNormalize

import arm_envs  # noqa: F401
from baselines import load_policy
from baselines.evaluate import evaluate
from baselines.policy import ObservationError
from baselines.rl.actor_format import ACTOR_JSON, ACTOR_NPZ
from baselines.rl.agents import GoalErrorPolicy, SB3Agent, load_agent, load_sb3
from baselines.rl.export import TOLERANCE, ExportError, compare_with_sb3, export_sb3, main
from baselines.rl.exported_policy import ExportedPolicy, load_exported
from baselines.rl.training import train
from baselines.rundir import AgentLoadError

torch.set_num_threads(1)

ROOT = Path(__file__).resolve().parent.parent
AGENTS = ROOT / "data" / "agents"
EE_DELTA = {"control_mode": "ee_delta"}
#: max |difference| per case, printed at the end of the module (pytest -s) for the report
DIFFERENCES: dict[str, float] = {}


def _observations(env_id: str, env_kwargs: dict[str, Any], n: int = 300, seed: int = 0) -> Any:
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
    "ppo_goal_error": _case(
        "ppo",
        "ArmReach-v0",
        GoalErrorPolicy,
        {"norm_obs_keys": ["observation"]},
        n_steps=64,
        policy_kwargs={"net_arch": [32, 32]},
    ),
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
        report = export_sb3(model, vecnormalize, directory, source={"model_sha256": digest})
        cases[name] = {
            "model": model,
            "vecnormalize": vecnormalize,
            "dir": directory,
            "report": report,
            "env_id": env_id,
            "env_kwargs": EE_DELTA if env_id == "ArmReach-v0" else {},
        }
    return cases


def _env(case: dict[str, Any]) -> gym.Env:
    return gym.make(case["env_id"], **case["env_kwargs"])


@pytest.fixture(scope="module", autouse=True)
def _report() -> Iterator[None]:
    yield
    if DIFFERENCES:
        print("\nmax |exported - SB3| per case:")
        for name, value in DIFFERENCES.items():
            print(f"  {name}: {value:.2e}")


# ------------------------------------------------------------------------------- equality
@pytest.mark.parametrize("name", list(CASES))
def test_exported_actions_equal_the_sb3_deterministic_actions(exported: dict, name: str) -> None:
    case = exported[name]
    policy = load_exported(case["dir"], _env(case))
    assert isinstance(policy, ExportedPolicy) and policy.algo == name.split("_")[0]
    observations = _observations(case["env_id"], case["env_kwargs"])
    difference = compare_with_sb3(policy, case["model"], case["vecnormalize"], observations)
    actions, _ = policy.predict(observations)
    assert actions.dtype == np.float32 and actions.shape == (300, *policy.action_space.shape)
    assert difference < TOLERANCE
    assert case["report"].max_abs_diff < TOLERANCE  # the export's own check
    if name.startswith("ppo"):
        assert np.any(np.abs(actions) == 1.0)  # the clipping to the bounds was exercised
    else:
        assert 0.05 < np.mean(np.abs(actions)) < 0.95  # tanh neither linear nor saturated
    DIFFERENCES[name] = difference


@pytest.mark.parametrize(
    "activation",
    [
        torch.nn.Tanh,
        torch.nn.ReLU,
        torch.nn.Sigmoid,
        torch.nn.SiLU,
        torch.nn.ELU,
        torch.nn.LeakyReLU,
        torch.nn.GELU,
    ],
)
def test_every_supported_activation_exports_exactly(
    activation: type[torch.nn.Module], tmp_path: Path
) -> None:
    model, vecnormalize = _model(
        "ppo",
        "ArmTrack-v0",
        "MlpPolicy",
        {},
        n_steps=64,
        policy_kwargs={"net_arch": [16, 16], "activation_fn": activation},
    )
    export_sb3(model, vecnormalize, tmp_path)
    policy = load_exported(tmp_path, gym.make("ArmTrack-v0"))
    observations = _observations("ArmTrack-v0", {}, n=200)
    assert compare_with_sb3(policy, model, vecnormalize, observations) < TOLERANCE


def test_unsupported_models_are_refused_by_name(tmp_path: Path) -> None:
    model, vecnormalize = _model(
        "ppo",
        "ArmTrack-v0",
        "MlpPolicy",
        {},
        n_steps=64,
        policy_kwargs={"net_arch": [8], "activation_fn": torch.nn.Softplus},
    )
    with pytest.raises(ExportError, match=r"activation torch\.nn\.modules\.activation\.Softplus"):
        export_sb3(model, vecnormalize, tmp_path)
    model, vecnormalize = _model("ppo", "ArmTrack-v0", "MlpPolicy", {}, n_steps=64, use_sde=True)
    with pytest.raises(ExportError, match="gSDE"):
        export_sb3(model, vecnormalize, tmp_path)
    assert not (tmp_path / ACTOR_JSON).exists()


@pytest.mark.parametrize("name", ["ArmReach-v0_ppo", "ArmReach-v0_sac", "ArmReach-v0_ppo_torque"])
def test_shipped_agents_load_from_the_safe_format_and_equal_their_sb3_model(name: str) -> None:
    path = AGENTS / name
    if not (path / ACTOR_JSON).is_file():
        pytest.fail(f"{path} has no {ACTOR_JSON}: export it (python -m baselines.rl.export)")
    run = json.loads((path / "run.json").read_text())
    env = gym.make(run["env_id"], **run["env_kwargs"])
    policy = load_policy(f"{run['algo']}:{path}", env)
    assert isinstance(policy, ExportedPolicy)  # the directory prefers the safe format
    spec = json.loads((path / ACTOR_JSON).read_text())
    digest = hashlib.sha256((path / "model.zip").read_bytes()).hexdigest()
    assert spec["source"]["model_sha256"] == digest  # exported from the model shipped beside it
    model, vecnormalize, _, _ = load_sb3(run["algo"], path)
    observations = _observations(run["env_id"], run["env_kwargs"])
    difference = compare_with_sb3(policy, model, vecnormalize, observations)
    assert difference < TOLERANCE
    DIFFERENCES[f"shipped {name}"] = difference


# ------------------------------------------------------------------------- the interface
def test_batched_and_unbatched_prediction(exported: dict) -> None:
    case = exported["ppo_goal_error"]
    env = _env(case)
    policy = load_exported(case["dir"], env)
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
    with pytest.raises(ValueError, match="one entry per observation row"):
        policy.predict(batch, episode_start=np.ones(3, dtype=bool))
    with pytest.raises(ValueError, match="deterministic action only"):
        policy.predict(obs, deterministic=False)
    with pytest.raises(ObservationError, match="shape"):
        policy.predict({**obs, "observation": obs["observation"][:5]})
    env.step(action)


def test_exported_agent_runs_in_sb3_evaluate_policy(exported: dict) -> None:
    case = exported["sac_her"]
    venv = make_vec_env("ArmReach-v0", n_envs=2, seed=0, env_kwargs=EE_DELTA)
    policy = load_policy(f"sac:{case['dir']}", _env(case))
    assert isinstance(policy, ExportedPolicy)
    rewards, lengths = evaluate_policy(policy, venv, n_eval_episodes=2, return_episode_rewards=True)
    assert len(rewards) == 2 and lengths == [150, 150] and all(np.isfinite(rewards))
    venv.close()


@pytest.mark.parametrize("algo", ["ppo", "exported"])
def test_exported_agent_runs_in_baselines_evaluate(exported: dict, algo: str) -> None:
    case = exported["ppo_goal_error"]
    result = evaluate("ArmReach-v0", f"{algo}:{case['dir']}", episodes=1, env_kwargs=EE_DELTA)
    assert 0.0 <= result["metrics"]["success_rate"] <= 1.0
    assert np.isfinite(result["metrics"]["final_distance_mean"])


# ------------------------------------------------------------------------ loading rules
def test_load_agent_prefers_the_export_and_a_zip_is_loaded_with_sb3(exported: dict) -> None:
    case = exported["ppo_goal_error"]
    env = _env(case)
    assert isinstance(load_agent("ppo", case["dir"], env), ExportedPolicy)
    assert isinstance(load_agent("ppo", case["dir"] / ACTOR_JSON, env), ExportedPolicy)
    assert isinstance(load_agent("exported", case["dir"], env), ExportedPolicy)
    assert isinstance(load_agent("ppo", case["dir"] / "model.zip", env), SB3Agent)
    with pytest.raises(AgentLoadError, match="holds a PPO actor, not SAC; use ppo:"):
        load_agent("sac", case["dir"], env)


def test_exported_only_refuses_the_sb3_files(exported: dict, tmp_path: Path) -> None:
    case = exported["ppo_goal_error"]
    (tmp_path / "model.zip").write_bytes((case["dir"] / "model.zip").read_bytes())
    with pytest.raises(AgentLoadError, match="holds no exported actor"):
        load_agent("exported", tmp_path, _env(case))
    with pytest.raises(FileNotFoundError, match="nowhere"):
        load_agent("exported", tmp_path / "nowhere", _env(case))


def test_an_export_older_than_the_model_beside_it_is_an_error(
    exported: dict, tmp_path: Path
) -> None:
    case = exported["ppo_goal_error"]
    for name in (ACTOR_JSON, ACTOR_NPZ, "vecnormalize.pkl"):
        (tmp_path / name).write_bytes((case["dir"] / name).read_bytes())
    (tmp_path / "model.zip").write_bytes(
        (exported["ppo_multi_input"]["dir"] / "model.zip").read_bytes()
    )
    with pytest.raises(AgentLoadError, match=r"exported from another model than .*re-export"):
        load_agent("ppo", tmp_path, _env(case))
    assert isinstance(load_agent("ppo", tmp_path / ACTOR_JSON, _env(case)), ExportedPolicy)


def test_loading_never_unpickles(exported: dict, monkeypatch: pytest.MonkeyPatch) -> None:
    """pickle, cloudpickle and torch.load raise, numpy may not allow pickles, and an audit hook
    fails on any class an unpickler looks up: loading and acting still work."""
    import cloudpickle

    def forbidden(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("unpickling during load_exported")

    real_np_load = np.load

    def np_load(*args: Any, **kwargs: Any) -> Any:
        assert kwargs.get("allow_pickle", False) is False
        return real_np_load(*args, **kwargs)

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
        patch.setattr(np, "load", np_load)
        active[0] = True
        try:
            policy = load_exported(case["dir"], env)
            action, _ = policy.predict(obs)
            via_spec = load_policy(f"sac:{case['dir']}", env)
            np.testing.assert_array_equal(via_spec.predict(obs)[0], action)
            shipped = load_policy(
                f"ppo:{AGENTS / 'ArmReach-v0_ppo'}", _env(exported["ppo_goal_error"])
            )
            assert isinstance(shipped, ExportedPolicy)
        finally:
            active[0] = False
    # the hook does catch unpickling: the SB3 statistics file is a pickle
    active[0] = True
    try:
        with pytest.raises(AssertionError, match="unpickler looked up"):
            pickle.loads((case["dir"] / "vecnormalize.pkl").read_bytes())
    finally:
        active[0] = False


@pytest.mark.parametrize("module", ["baselines.rl.exported_policy", "baselines.rl.export"])
def test_the_loader_imports_neither_torch_nor_sb3(module: str) -> None:
    """From its own module and from baselines.rl.export, where it has always been importable."""
    code = (
        "import sys, gymnasium as gym, arm_envs\n"
        f"from {module} import load_exported\n"
        "env = gym.make('ArmReach-v0', control_mode='ee_delta')\n"
        f"policy = load_exported({str(AGENTS / 'ArmReach-v0_ppo')!r}, env)\n"
        "obs, _ = env.reset(seed=0)\n"
        "for _ in range(150):\n"
        "    obs, _, _, _, info = env.step(policy.predict(obs)[0])\n"
        "heavy = sorted(m for m in ('torch', 'stable_baselines3') if m in sys.modules)\n"
        "print(heavy, info['is_success'])\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["[]", "True"]


# ----------------------------------------------------------------------- tampered files
def _rewrite_npz(directory: Path, edit: Callable[[dict[str, np.ndarray]], None]) -> None:
    """Change the arrays of actor.npz and record the new digest (so the shape/dtype checks,
    not the digest check, must catch the change)."""
    with np.load(directory / ACTOR_NPZ, allow_pickle=False) as archive:
        arrays = {name: archive[name] for name in archive.files}
    edit(arrays)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, array in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.asanyarray(array), allow_pickle=True)
            archive.writestr(f"{name}.npy", member.getvalue())
    (directory / ACTOR_NPZ).write_bytes(buffer.getvalue())
    spec = json.loads((directory / ACTOR_JSON).read_text())
    spec["weights"]["sha256"] = hashlib.sha256(buffer.getvalue()).hexdigest()
    (directory / ACTOR_JSON).write_text(json.dumps(spec))


def _edit_json(edit: Callable[[dict[str, Any]], None]) -> Callable[[Path], None]:
    def apply(directory: Path) -> None:
        spec = json.loads((directory / ACTOR_JSON).read_text())
        edit(spec)
        (directory / ACTOR_JSON).write_text(json.dumps(spec))

    return apply


def _edit_arrays(edit: Callable[[dict[str, np.ndarray]], None]) -> Callable[[Path], None]:
    return lambda directory: _rewrite_npz(directory, edit)


def _set(path: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def edit(spec: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        node: Any = spec
        for part in parents:
            node = node[int(part)] if isinstance(node, list) else node[part]
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value

    return edit


def _raw_json(text: Callable[[str], str]) -> Callable[[Path], None]:
    def apply(directory: Path) -> None:
        path = directory / ACTOR_JSON
        path.write_text(text(path.read_text()))

    return apply


def _object_array(arrays: dict[str, np.ndarray]) -> None:
    arrays["layers.0.bias"] = np.array([object()] * len(arrays["layers.0.bias"]), dtype=object)


def _flip_a_byte(directory: Path) -> None:
    data = bytearray((directory / ACTOR_NPZ).read_bytes())
    data[-100] ^= 0xFF
    (directory / ACTOR_NPZ).write_bytes(bytes(data))


TAMPERING: dict[str, tuple[Callable[[Path], None], str, str]] = {
    # name: (change, file named in the error, the field/array and reason it names)
    "unknown top-level key": (
        _edit_json(_set("comment", "hi")),
        ACTOR_JSON,
        r"top level: unknown key\(s\) \['comment'\]",
    ),
    "unknown nested key": (
        _edit_json(_set("layers.0.dropout", 0.5)),
        ACTOR_JSON,
        r"layers\[0\]: unknown key\(s\) \['dropout'\]",
    ),
    "missing key": (
        _edit_json(lambda spec: spec["action"].pop("squash")),
        ACTOR_JSON,
        r"action: missing key\(s\) \['squash'\]",
    ),
    "layer sizes do not chain": (
        _edit_json(_set("layers.1.in_features", 31)),
        ACTOR_JSON,
        r"layers\[1\].in_features: is 31, but layers\[0\].out_features give 32",
    ),
    "output does not fit the action": (
        _edit_json(_set("action.shape", [4])),
        ACTOR_JSON,
        r"layers\[2\].out_features: is 3, but action.shape \[4\] needs 4",
    ),
    "unknown activation": (
        _edit_json(_set("layers.0.activation", {"name": "os.system"})),
        ACTOR_JSON,
        r"layers\[0\].activation.name: unknown value 'os.system'",
    ),
    "squash that does not fit the algorithm": (
        _edit_json(_set("action.squash", "tanh")),
        ACTOR_JSON,
        r"action.squash: a PPO actor has squash null, got \"tanh\"",
    ),
    "wrong version": (
        _edit_json(_set("format_version", 2)),
        ACTOR_JSON,
        r"format_version: this loader reads 1, got 2",
    ),
    "weights outside the directory": (
        _edit_json(_set("weights.file", "../actor.npz")),
        ACTOR_JSON,
        r"weights.file: must be a plain .npz file name",
    ),
    "a string where a number belongs": (
        _edit_json(_set("normalization.epsilon", "1e-8")),
        ACTOR_JSON,
        r"normalization.epsilon: expected a finite number, got \"1e-8\"",
    ),
    "NaN": (
        _raw_json(lambda text: text.replace('"clip_obs": 10.0', '"clip_obs": NaN')),
        ACTOR_JSON,
        r"not valid JSON \(NaN is not valid JSON",
    ),
    "duplicate key": (
        _raw_json(lambda text: text.replace('"algo": "ppo"', '"algo": "ppo", "algo": "sac"')),
        ACTOR_JSON,
        r"duplicate key 'algo'",
    ),
    "not JSON": (_raw_json(lambda text: text[: len(text) // 2]), ACTOR_JSON, r"not valid JSON"),
    "weights changed behind the digest": (
        _flip_a_byte,
        ACTOR_NPZ,
        r"SHA-256 .* differs from weights.sha256",
    ),
    "float64 weights": (
        _edit_arrays(lambda a: a.update({"layers.0.weight": a["layers.0.weight"].astype(float)})),
        ACTOR_NPZ,
        r"array 'layers.0.weight': dtype <f8, expected <f4 \(float32\)",
    ),
    "wrong shape": (
        _edit_arrays(lambda a: a.update({"layers.1.bias": a["layers.1.bias"][:-1]})),
        ACTOR_NPZ,
        r"array 'layers.1.bias': shape \[31\], expected \[32\]",
    ),
    "missing array": (
        _edit_arrays(lambda a: a.pop("obs_rms.observation.var")),
        ACTOR_NPZ,
        r"missing array\(s\) \['obs_rms.observation.var'\]",
    ),
    "extra array": (
        _edit_arrays(lambda a: a.update({"payload": np.zeros(3, np.float32)})),
        ACTOR_NPZ,
        r"unexpected array\(s\) \['payload'\]",
    ),
    "an array that needs a pickle": (
        _edit_arrays(_object_array),
        ACTOR_NPZ,
        r"array 'layers.0.bias': dtype \|O",
    ),
    "non-finite weights": (
        _edit_arrays(lambda a: a["layers.2.weight"].__setitem__((0, 0), np.inf)),
        ACTOR_NPZ,
        r"array 'layers.2.weight': holds non-finite values",
    ),
    "negative variance": (
        _edit_arrays(lambda a: a["obs_rms.observation.var"].__setitem__(0, -1.0)),
        ACTOR_NPZ,
        r"array 'obs_rms.observation.var': a variance must not be negative",
    ),
}


@pytest.mark.parametrize("name", list(TAMPERING))
def test_tampered_files_are_clear_errors_naming_file_and_field(
    name: str, exported: dict, tmp_path: Path
) -> None:
    change, culprit, message = TAMPERING[name]
    for file in (ACTOR_JSON, ACTOR_NPZ):
        (tmp_path / file).write_bytes((exported["ppo_goal_error"]["dir"] / file).read_bytes())
    pickles_before = _count_find_class()
    change(tmp_path)
    with pytest.raises(AgentLoadError, match=rf"{tmp_path / culprit}.*{message}"):
        load_exported(tmp_path, _env(exported["ppo_goal_error"]))
    assert _count_find_class() == pickles_before


_FIND_CLASS: list[int] = [0]


def _count_find_class() -> int:
    """How many classes unpicklers have looked up so far in this process."""
    if _FIND_CLASS[0] == 0:
        _FIND_CLASS[0] = 1

        def count(event: str, args: tuple) -> None:
            if event == "pickle.find_class":
                _FIND_CLASS[0] += 1

        sys.addaudithook(count)
    return _FIND_CLASS[0]


def test_spaces_that_do_not_fit_the_env_are_errors_naming_the_field(exported: dict) -> None:
    directory = exported["ppo_goal_error"]["dir"]
    with pytest.raises(AgentLoadError, match=r"action.shape \[3\] does not match .*\(7,\)"):
        load_exported(directory, gym.make("ArmReach-v0", control_mode="torque"))
    with pytest.raises(AgentLoadError, match=r"observation.shapes has keys .*Box"):
        load_exported(directory, gym.make("ArmTrack-v0"))
    bounds = np.full(3, 2.0, np.float32)
    rescaled = gym.wrappers.RescaleAction(gym.make("ArmReach-v0", **EE_DELTA), -bounds, bounds)
    with pytest.raises(AgentLoadError, match=r"action.low \[-1.0, -1.0, -1.0\] does not match"):
        load_exported(directory, rescaled)
    box = exported["ppo_mlp_box"]["dir"]
    with pytest.raises(AgentLoadError, match=rf"{box / ACTOR_JSON}: observation.shape \[42\]"):
        load_exported(box, gym.make("ArmImpedance-v0"))


# --------------------------------------------------------------------------- the CLIs
SMALL_PPO = """
ArmReach-v0:
  env_kwargs: "dict(control_mode='ee_delta')"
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
    assert not (run / ACTOR_JSON).exists()  # only on request
    assert isinstance(load_agent("ppo", run, gym.make("ArmReach-v0", **EE_DELTA)), SB3Agent)

    out = tmp_path / "shared"
    assert main([str(run), str(out)]) == 0
    printed = capsys.readouterr().out
    assert "differ from the SB3 model's by at most" in printed and f"ppo:{out}" in printed
    assert sorted(path.name for path in out.iterdir()) == [ACTOR_JSON, ACTOR_NPZ, "run.json"]
    result = evaluate("ArmReach-v0", f"exported:{out}", episodes=1)  # env kwargs from run.json
    assert result["env_kwargs"] == EE_DELTA
    spec = json.loads((out / ACTOR_JSON).read_text())
    assert spec["source"]["num_timesteps"] == 128 and spec["source"]["env_kwargs"] == EE_DELTA
    assert main([str(tmp_path / "missing"), str(out)]) == 2
    assert "not found" in capsys.readouterr().err

    # --export, then --resume: the export follows the newest model.zip
    train("ppo", "ArmReach-v0", out=run, resume=True, timesteps=256, export=True, **quiet)
    spec = json.loads((run / ACTOR_JSON).read_text())
    assert spec["source"]["num_timesteps"] == 256
    assert (
        spec["source"]["model_sha256"]
        == hashlib.sha256((run / "model.zip").read_bytes()).hexdigest()
    )
    assert isinstance(load_agent("ppo", run, gym.make("ArmReach-v0", **EE_DELTA)), ExportedPolicy)
