"""Property-based tests (hypothesis) over every public input of arm_envs and baselines.

The property, for each input: it either raises a *clear* error -- a `ValueError`, `TypeError`
(`ConfigError`, `ObservationError` are `ValueError`s) or `gymnasium.error.Error`, whose message
names the input -- or it gives a finite, valid result (an observation in the observation space
with finite entries, a finite reward, an action in the action space, an IK solution within the
joint limits whose residual is what it says). Never a crash from deep inside numpy/MuJoCo, a
hang (every call runs under an alarm), or a NaN.

Inputs: env actions (any dtype, shape and value, for every env id and control mode), reset options
and seeds, env constructor kwargs, `solve_ik` / `solve_ik_batch` arguments, policy observations
(`make_policy(...).predict`), policy gains, and YAML config text (`load_yaml`,
`make_policy(config=)`).

Known issues (bugs found by these tests, reported, not fixed yet) are listed in `KNOWN_ISSUES`:
where a case hits one, it is counted under that name instead of failing. Delete an entry once
the bug is fixed, and the property is strict again.

Counts: the cases tried per input (accepted / rejected with a clear error / known issue) are
printed at the end of the module (visible with `pytest -s`, and in the terminal summary).
`ARM_ENVS_HYPOTHESIS_EXAMPLES=N` sets max_examples of every test to N (and draws fresh random
examples, where the default run is derandomized for CI); `ARM_ENVS_HYPOTHESIS_REPORT=file.json`
also writes the counts as JSON.
"""

from __future__ import annotations

import functools
import inspect
import json
import math
import os
import signal
import tempfile
import warnings
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import yaml
from gymnasium.envs.registration import load_env_creator
from hypothesis import HealthCheck, Phase, currently_in_test_context, event, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from arm_envs import ENV_IDS
from arm_envs.control import CONTROL_MODES
from arm_envs.ik import solve_ik, solve_ik_batch
from arm_envs.robot import COURSE_POSTURE, Arm
from baselines import CLASSICAL_POLICIES, make_policy, policy_names
from baselines.config import ConfigError, load_yaml

# ----------------------------------------------------------------------------- settings
pytestmark = pytest.mark.slow  # (thousands of generated cases)

_EXAMPLES_OVERRIDE = os.environ.get("ARM_ENVS_HYPOTHESIS_EXAMPLES")
#: Seconds one call may take before it counts as a hang.
HANG_SECONDS = 30.0
#: Errors that count as clear (given a message that names the input); FileNotFoundError for a
#: missing xml_file / config file.
CLEAR_ERRORS: tuple[type[BaseException], ...] = (
    ValueError,
    TypeError,
    gym.error.Error,
    FileNotFoundError,
)


def examples(default: int) -> settings:
    """Hypothesis settings: `default` examples (sized for the file's < 60 s), or the override."""
    count = int(_EXAMPLES_OVERRIDE) if _EXAMPLES_OVERRIDE else default
    return settings(
        max_examples=count,
        deadline=None,
        derandomize=_EXAMPLES_OVERRIDE is None,
        database=None if _EXAMPLES_OVERRIDE is None else settings.default.database,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
        # A debugging aid: report the first failing example at once, unshrunk.
        phases=[
            p
            for p in Phase
            if not (os.environ.get("ARM_ENVS_HYPOTHESIS_NO_SHRINK") and p is Phase.shrink)
        ],
    )


#: Bugs found by these tests and not fixed yet: name -> what goes wrong (see the module notes).
KNOWN_ISSUES: dict[str, str] = {
    "huge-action-nan-reward": (
        "a finite action with |a| > ~1e154 overflows |a|^2 in the reward: the reward is NaN"
    ),
    "ee-site-none-segfault": (
        "ee_site=None (an env kwarg, or Arm(model, ee_site=None)) crashes the process with a "
        "segmentation fault in mujoco.mj_name2id (robot.py, Arm.__init__); this test skips it"
    ),
    "int-overflow": (
        "a Python int too large for float64 (10**400) raises OverflowError from np.asarray "
        "instead of a TypeError/ValueError naming the input (actions, reset options, IK args)"
    ),
    "ik-huge-target": (
        "solve_ik with |target| > ~1e154 returns error=inf and q left over from the previous "
        "solve on that arm (depends on call history)"
    ),
    "policy-huge-observation": (
        "computed_torque / osc / resolved_rate* return a NaN action for finite observations with "
        "entries above ~1e150 (overflow in the dynamics; predict clips, and np.clip keeps NaN); "
        "resolved_rate then keeps NaN in its integrated reference, so every later action of "
        "that row is NaN until episode_start (no desired_goal change resets it on ArmTrack / "
        "ArmImpedance)"
    ),
    "options-mixed-keys": (
        "reset options with unknown keys of mixed types ({0: 1, 'x': 2}) raise TypeError \"'<' "
        "not supported between instances of 'int' and 'str'\" from sorted() in check_option_keys"
    ),
    "gain-unclear-error": (
        "make_policy(name, env, posture=<strings, dict, ragged list>) fails inside numpy "
        "(as_posture's np.asarray: 'could not convert string to float', 'float() argument "
        "must be ... not dict') without naming posture"
    ),
    "tiny-duration-zero-division": (
        "ArmTrack-v0(duration=1e-308) passes validation, then reset raises ZeroDivisionError "
        "in MinJerk.__call__ (trajectories.py: / self.duration**2 underflows to 0)"
    ),
    "gain-nan-action": (
        "finite gains that make the control law overflow give NaN actions: joint_trajectory "
        "(and computed_torque) with kd=5e-324 (kp/kd = inf, inf * 0 = NaN), osc with "
        "posture=[1e308]*7"
    ),
    "policy-env-mismatch": (
        "make_policy accepts envs whose observation lacks what the controller reads: e.g. ik on "
        "ArmTrack-v0, impedance/osc on ArmImpedance-v0 (layout names ee_pos_ref, not x_ref); "
        "predict then raises KeyError on every valid observation. Those pairs are left out"
    ),
    "ik-batch-ragged": (
        "solve_ik_batch(arm, targets, q0=[[0]*7, [0]*6]) (a ragged q0) raises numpy's ValueError "
        "'setting an array element with a sequence' from np.ndim(q0), not naming q0"
    ),
    "osc-singular": (
        "osc's predict raises numpy.linalg.LinAlgError('Singular matrix') at a singular "
        "configuration, e.g. q = 0 (the arm straight up, a valid reset qpos): "
        "np.linalg.inv(J M^-1 J^T) in task_space.py"
    ),
    "predict-unclear-error": (
        "predict on a ragged nested list raises numpy's ValueError 'setting an array element "
        "with a sequence ... inhomogeneous shape', and on a list mixing bytes and str a "
        "UnicodeDecodeError, neither naming the observation"
    ),
    "runtime-error-infeasible-sampling": (
        "kwargs or reset options that leave nothing to sample (min_height=5, an infeasible "
        "options['reference']) raise RuntimeError at reset, after up to 10,000 tries, "
        "instead of a ValueError (at construction for kwargs)"
    ),
    "kwarg-unclear-error": (
        "some constructor kwargs of the wrong type fail deep inside numpy/MuJoCo/Python with a "
        "message that does not name them (kp='abc', ee_site=5, camera_name=5, width='abc', "
        "target_joint_fraction='a', ...)"
    ),
    "kwarg-unvalidated": (
        "some constructor kwargs are not validated at all: frame_skip=2**40 (one step would "
        "take days), width/height <= 0 or huge, default_camera_config junk (fails at render)"
    ),
    "config-unclear-error": (
        "config files that are valid YAML but malformed raise raw TypeError/ValueError/"
        "IndexError/RecursionError/UnicodeDecodeError without the file's name (mixed-type "
        "keys, a policy entry or env override that is not a mapping, '!!float ' (IndexError "
        "inside PyYAML), !!float abc, bad timestamps, deep nesting, non-UTF-8 bytes)"
    ),
}
#: Issues still open: remove a name when its bug is fixed.
OPEN_ISSUES: set[str] = set()  # every issue found has been fixed: the tests are strict

# ----------------------------------------------------------------------------- counting
COUNTS: Counter[tuple[str, str]] = Counter()


def record(input_name: str, outcome: str) -> None:
    """Count one case of `input_name` with `outcome` (also a hypothesis event)."""
    COUNTS[(input_name, outcome)] += 1
    if currently_in_test_context():
        event(f"{input_name}: {outcome}")


def known_issue(name: str, input_name: str) -> bool:
    """Whether `name` is still open; if so, the case is counted under it."""
    assert name in KNOWN_ISSUES, name
    if name in OPEN_ISSUES:
        record(input_name, f"known issue: {name}")
        return True
    return False


def counts_table() -> list[str]:
    inputs = sorted({name for name, _ in COUNTS})
    lines = ["hypothesis cases tried per input:"]
    for name in inputs:
        outcomes = {outcome: n for (key, outcome), n in COUNTS.items() if key == name}
        total = outcomes.pop("tried", 0)
        detail = ", ".join(f"{outcome} {n}" for outcome, n in sorted(outcomes.items()))
        lines.append(f"  {name}: {total} ({detail})")
    return lines


@pytest.fixture(scope="module", autouse=True)
def _report_counts(request: pytest.FixtureRequest) -> Iterator[None]:
    yield
    text = "\n" + "\n".join(counts_table())
    # Past the output capture, so that the counts show without -s too.
    capture = request.config.pluginmanager.get_plugin("capturemanager")
    if capture is not None:
        with capture.global_and_fixture_disabled():
            print(text)
    else:
        print(text)
    path = os.environ.get("ARM_ENVS_HYPOTHESIS_REPORT")
    if path:
        table: dict[str, dict[str, int]] = {}
        for (name, outcome), n in COUNTS.items():
            table.setdefault(name, {})[outcome] = n
        Path(path).write_text(json.dumps(table, indent=2, sort_keys=True))


# ----------------------------------------------------------------------------- calling
class HangError(Exception):
    """A call ran longer than HANG_SECONDS."""


@contextmanager
def time_limit(seconds: float, what: str) -> Iterator[None]:
    """Raise `HangError` if the block runs over `seconds` (POSIX main thread; else no limit)."""
    if not hasattr(signal, "setitimer"):
        yield
        return

    def alarm(signum: int, frame: Any) -> None:
        raise HangError(f"{what} took more than {seconds} s")

    try:
        previous = signal.signal(signal.SIGALRM, alarm)
    except ValueError:  # not the main thread
        yield
        return
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


@dataclass
class Outcome:
    """What one call gave: a value, or a clear error."""

    value: Any = None
    error: BaseException | None = None
    warnings: list[str] = field(default_factory=list)


def names_input(error: BaseException, names: tuple[str, ...], values: tuple[Any, ...] = ()) -> bool:
    """Whether the message names one of `names` (or `values`: "camera 'x' not found" names it)."""
    message = str(error).lower()
    if any(name.lower() in message or name.lower().replace("_", " ") in message for name in names):
        return True
    for value in values:
        text = repr(value).lower()
        if isinstance(value, str) and len(value) >= 2 and len(text) < 60 and text in message:
            return True
    # "site '' not found" for ee_site='', "camera 'x' not found" for camera_name='x'
    for name, value in zip(names, values, strict=False):
        if isinstance(value, str) and any(
            f"{part} {value!r}".lower() in message for part in name.split("_") if len(part) > 2
        ):
            return True
    return False


def attempt(
    input_name: str,
    call: Callable[[], Any],
    names: tuple[str, ...],
    known: Callable[[BaseException], str | None] | None = None,
    values: tuple[Any, ...] = (),
) -> Outcome:
    """Run `call`; a clear error naming one of `names` is fine, anything else fails the test.

    `known(error)` may name an open known issue that the error is an instance of; then the case
    is counted under that issue and returned as a (rejected) outcome.
    """
    record(input_name, "tried")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            with time_limit(HANG_SECONDS, input_name):
                value = call()
        except HangError:
            raise
        except Exception as error:
            issue = known(error) if known is not None else None
            if issue is not None and known_issue(issue, input_name):
                return Outcome(error=error)
            if not isinstance(error, CLEAR_ERRORS):
                raise AssertionError(
                    f"{input_name}: {type(error).__name__} is not a clear error "
                    f"(expected ValueError/TypeError/gym.error.Error): {error}"
                ) from error
            if not names_input(error, names, values):
                raise AssertionError(
                    f"{input_name}: the {type(error).__name__} does not name the input "
                    f"(one of {list(names)}): {error}"
                ) from error
            record(input_name, "rejected")
            return Outcome(error=error)
    record(input_name, "accepted")
    if any(issubclass(w.category, np.exceptions.ComplexWarning) for w in caught):
        record(input_name, "accepted with ComplexWarning (imaginary part dropped)")
    return Outcome(value=value, warnings=[f"{w.category.__name__}: {w.message}" for w in caught])


def is_overflow(error: BaseException) -> str | None:
    return "int-overflow" if isinstance(error, OverflowError) else None


def max_abs(value: Any) -> float:
    """The largest |entry| of a numeric value (0 for what does not convert)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            array = np.abs(np.asarray(value, dtype=np.float64))
    except (TypeError, ValueError, OverflowError):
        if isinstance(value, dict):
            return max((max_abs(v) for v in value.values()), default=0.0)
        if isinstance(value, (list, tuple)):
            return max((max_abs(v) for v in value), default=0.0)
        return 0.0
    return float(np.max(array)) if array.size else 0.0


# ----------------------------------------------------------------------------- checks
def leaves(observation: Any) -> Iterator[tuple[str, Any]]:
    if isinstance(observation, dict):
        yield from observation.items()
    else:
        yield "observation", observation


def check_observation(space: gym.Space, observation: Any, context: str) -> None:
    """Finite entries, fresh numpy arrays, and within `space`."""
    for key, value in leaves(observation):
        assert isinstance(value, np.ndarray), f"{context}: observation[{key!r}] is {type(value)}"
        assert np.all(np.isfinite(value)), f"{context}: observation[{key!r}] is not finite: {value}"
    assert space.contains(observation), f"{context}: observation not in {space}: {observation}"


def check_step(
    env: gym.Env, result: tuple, context: str, action: Any = None, input_name: str = "action"
) -> bool:
    """A valid step result; returns whether the episode ended by divergence."""
    observation, reward, terminated, truncated, info = result
    check_observation(env.observation_space, observation, context)
    assert isinstance(info, dict)
    assert isinstance(terminated, (bool, np.bool_)) and isinstance(truncated, (bool, np.bool_))
    if not math.isfinite(float(reward)):
        if max_abs(action) > 1e150 and known_issue("huge-action-nan-reward", input_name):
            return bool(info.get("diverged", False))
        raise AssertionError(f"{context}: reward {reward} is not finite (info {info})")
    if info.get("diverged"):
        assert truncated and isinstance(info.get("divergence"), str), info
        return True
    return False


# ----------------------------------------------------------------------------- envs
#: Variants of the default kwargs that unlock more control modes.
VARIANTS: dict[str, list[dict[str, Any]]] = {"ArmTrack-v0": [{}, {"reference": "task"}]}


def _supported(env_id: str) -> list[tuple[str, str, str]]:
    cases = []
    for variant in VARIANTS.get(env_id, [{}]):
        for mode in CONTROL_MODES:
            try:
                gym.make(env_id, control_mode=mode, **variant).close()
            except ValueError:
                continue
            label = ",".join(f"{k}={v}" for k, v in variant.items())
            cases.append((env_id, mode, label))
    return cases


#: (env id, control mode, variant label) for every env id and control mode it supports.
ENV_CASES = [case for env_id in ENV_IDS for case in _supported(env_id)]


def _variant(env_id: str, label: str) -> dict[str, Any]:
    for variant in VARIANTS.get(env_id, [{}]):
        if ",".join(f"{k}={v}" for k, v in variant.items()) == label:
            return variant
    raise KeyError(label)


@functools.cache
def cached_env(env_id: str, mode: str, label: str = "") -> gym.Env:
    """One env per case for the whole module (building one costs ~20-50 ms)."""
    return gym.make(env_id, control_mode=mode, **_variant(env_id, label))


def case_id(case: tuple[str, str, str]) -> str:
    return "-".join(part for part in case if part)


# ----------------------------------------------------------------------------- strategies
SPECIAL_FLOATS = [
    math.nan,
    math.inf,
    -math.inf,
    0.0,
    -0.0,
    1.0,
    -1.0,
    5e-324,
    1e-300,
    1e154,
    1e300,
    -1e300,
    1.7976931348623157e308,
]
NUMERIC_DTYPES = [
    np.float16,
    np.float32,
    np.float64,
    np.longdouble,
    np.int8,
    np.int16,
    np.int32,
    np.int64,
    np.uint8,
    np.uint64,
    np.bool_,
    np.complex64,
    np.complex128,
]
OTHER_DTYPES = ["U4", "S4", "datetime64[s]", "timedelta64[s]"]

any_float = st.one_of(st.floats(), st.sampled_from(SPECIAL_FLOATS))
numeric_text = any_float.map(repr)
scalar = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    any_float,
    st.complex_numbers(),
    st.text(max_size=6),
    st.binary(max_size=6),
    numeric_text,
)
nested = st.recursive(
    scalar,
    lambda children: st.one_of(
        st.lists(children, max_size=8),
        st.tuples(children, children),
        st.dictionaries(st.text(max_size=3), children, max_size=3),
    ),
    max_leaves=24,
)


def mostly(valid: st.SearchStrategy[Any], junk: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    """`valid` three times in four, else `junk`: enough valid cases to test the results too."""
    # junk on the largest draw: hypothesis starts from (and shrinks towards) small draws
    return st.integers(0, 3).flatmap(lambda i: junk if i == 3 else valid)


def shapes_near(shape: tuple[int, ...]) -> st.SearchStrategy[tuple[int, ...]]:
    """The right shape (often), its batched / transposed relatives, and any small shape."""
    related = [shape, (1, *shape), (*shape, 1), (2, *shape), shape[:-1] if shape else (1,)]
    if shape:
        related += [(shape[0] + 1,), (max(shape[0] - 1, 0),), (0,)]
    return st.one_of(
        st.sampled_from(related[:1] * 3 + related),
        hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=8),
    )


def arrays_of(shape: st.SearchStrategy[tuple[int, ...]]) -> st.SearchStrategy[np.ndarray]:
    """numpy arrays of any numeric dtype (full value range: NaN, inf, extremes) or odd dtypes."""
    numeric = st.sampled_from(NUMERIC_DTYPES).flatmap(
        lambda dtype: hnp.arrays(np.dtype(dtype), shape)
    )
    other = st.sampled_from(OTHER_DTYPES).flatmap(lambda dtype: hnp.arrays(np.dtype(dtype), shape))
    return st.one_of(numeric, numeric, other)


def vectors(size: int, low: float, high: float) -> st.SearchStrategy[np.ndarray]:
    """Plausible float64 vectors (uniform in [low, high]) plus edge values."""
    element = st.one_of(st.floats(low, high), st.sampled_from([low, high, 0.0]))
    return hnp.arrays(np.float64, (size,), elements=element)


def any_value_of_shape(shape: tuple[int, ...]) -> st.SearchStrategy[Any]:
    """Everything a caller might pass where an array of `shape` is expected."""
    size = int(np.prod(shape)) if shape else 1
    mixed = st.one_of(st.integers(), any_float, st.booleans(), numeric_text)
    return st.one_of(
        arrays_of(shapes_near(shape)),
        hnp.arrays(np.float64, shape, elements=any_float),
        st.lists(mixed, min_size=size, max_size=size),
        st.lists(mixed, min_size=size, max_size=size).map(lambda xs: np.array(xs, dtype=object)),
        st.lists(numeric_text, min_size=size, max_size=size).map(np.array),
        nested,
    )


def in_shape_floats(shape: tuple[int, ...]) -> st.SearchStrategy[np.ndarray]:
    """Arrays of the right shape and any float dtype, any values (finite ones mostly)."""
    dtypes = st.sampled_from([np.float16, np.float32, np.float64])
    return dtypes.flatmap(
        lambda dtype: hnp.arrays(
            np.dtype(dtype),
            shape,
            elements=st.one_of(
                st.floats(-2.0, 2.0, width=np.dtype(dtype).itemsize * 8),
                hnp.from_dtype(np.dtype(dtype)),
            ),
        )
    )


# ----------------------------------------------------------------------------- 1. actions
@pytest.mark.parametrize("case", ENV_CASES, ids=case_id)
@examples(120)
@given(data=st.data())
def test_step_with_any_action(case: tuple[str, str, str], data: st.DataObject) -> None:
    """Any action: a clear error naming "action", or a valid step; the env stays usable."""
    env = cached_env(*case)
    shape = env.action_space.shape
    env.reset(seed=data.draw(st.integers(0, 2**16), label="seed"))
    action = data.draw(any_value_of_shape(shape), label="action")
    outcome = attempt("action", lambda: env.step(action), ("action",), known=is_overflow)
    diverged = False
    if outcome.error is None:
        diverged = check_step(env, outcome.value, f"{case_id(case)} action {action!r}", action)
    if diverged:
        env.reset(seed=0)
    # Whatever happened, the env is still usable.
    check_step(env, env.step(np.zeros(shape, dtype=np.float32)), "a zero action after that")


@pytest.mark.parametrize("case", ENV_CASES, ids=case_id)
@examples(30)
@given(data=st.data())
def test_sequences_of_extreme_actions(case: tuple[str, str, str], data: st.DataObject) -> None:
    """Runs of in-shape actions of any magnitude: finite observations, or a flagged divergence."""
    env = cached_env(*case)
    shape = env.action_space.shape
    env.reset(seed=data.draw(st.integers(0, 2**16), label="seed"))
    extremes = hnp.arrays(np.float32, shape, elements=st.sampled_from([-1.0, 1.0, -1e6, 1e6]))
    steps = data.draw(
        st.lists(st.one_of(in_shape_floats(shape), extremes), min_size=1, max_size=30),
        label="actions",
    )
    for action in steps:
        outcome = attempt("action sequence", lambda a=action: env.step(a), ("action",))
        if outcome.error is not None:
            continue
        if check_step(env, outcome.value, f"{case_id(case)} action {action!r}", action):
            record("action sequence", "divergence")
            env.reset(seed=0)


# ----------------------------------------------------------------------------- 2. reset
OPTION_SUBKEYS = [
    "start_qpos",
    "goal_qpos",
    "goal_pos",
    "free_move",
    "slide",
    "time",
    "duration",
    "force",
    "target",
    "qpos",
    "reference",
    "disturbance",
]


def option_values() -> st.SearchStrategy[Any]:
    """Plausible option values (positions, joint vectors, pulse lists) and junk."""
    position = vectors(3, -1.2, 1.5)
    joints = vectors(7, -3.2, 3.2)
    pulse = st.fixed_dictionaries(
        {
            "time": st.one_of(st.floats(0, 5), any_float),
            "duration": st.floats(0, 1),
            "force": st.one_of(vectors(3, -100, 100), any_value_of_shape((3,))),
        }
    )
    sub = st.dictionaries(
        st.one_of(st.sampled_from(OPTION_SUBKEYS), st.text(max_size=4)),
        st.one_of(position, joints, any_value_of_shape((3,)), any_value_of_shape((7,))),
        max_size=3,
    )
    return st.one_of(
        position,
        joints,
        st.booleans(),
        st.lists(pulse, max_size=3),
        sub,
        any_value_of_shape((3,)),
        any_value_of_shape((7,)),
    )


def reset_options(valid: tuple[str, ...]) -> st.SearchStrategy[Any]:
    keys = st.one_of(
        st.sampled_from(list(valid)),
        st.sampled_from(OPTION_SUBKEYS),
        st.text(max_size=6),
        st.integers(),
    )
    return st.one_of(
        st.none(),
        st.dictionaries(st.sampled_from(list(valid)), option_values(), max_size=len(valid)),
        st.dictionaries(keys, option_values(), max_size=4),
        nested,
    )


@pytest.mark.parametrize("case", ENV_CASES, ids=case_id)
@examples(80)
@given(data=st.data())
def test_reset_with_any_options(case: tuple[str, str, str], data: st.DataObject) -> None:
    """Any options: a clear error naming the options, or a valid start that steps finitely."""
    env = cached_env(*case)
    options = data.draw(reset_options(env.unwrapped.task.option_keys), label="options")
    seed = data.draw(st.integers(0, 2**16), label="seed")

    def known(error: BaseException) -> str | None:
        if isinstance(error, RuntimeError) and "could not sample" in str(error):
            return "runtime-error-infeasible-sampling"
        if isinstance(error, TypeError) and "not supported between instances" in str(error):
            return "options-mixed-keys"
        return is_overflow(error)

    outcome = attempt(
        "reset options", lambda: env.reset(seed=seed, options=options), ("option",), known=known
    )
    if outcome.error is not None:
        env.reset(seed=0)  # a failed reset leaves a usable env
        check_step(env, env.step(env.action_space.sample()), "a step after a rejected reset")
        return
    observation, _ = outcome.value
    check_observation(env.observation_space, observation, f"reset with {options!r}")
    if isinstance(options, dict) and "qpos" in options:
        vector = observation["observation"] if isinstance(observation, dict) else observation
        layout = env.unwrapped.task.observation_layout
        np.testing.assert_allclose(vector[layout["q"]], np.asarray(options["qpos"], float))
    if isinstance(options, dict) and "target" in options and isinstance(observation, dict):
        target = np.asarray(options["target"], dtype=np.float64)
        np.testing.assert_allclose(observation["desired_goal"], target)
    for _ in range(3):
        if check_step(env, env.step(np.zeros(env.action_space.shape)), f"after {options!r}"):
            record("reset options", "divergence after reset")
            break


@pytest.mark.parametrize("env_id", list(ENV_IDS))
@examples(60)
@given(
    seed=mostly(
        st.one_of(st.none(), st.integers(0, 2**70)),
        st.one_of(
            st.integers(max_value=-1),
            any_float,
            st.booleans(),
            st.text(max_size=4),
            st.integers(0, 2**63 - 1).map(np.int64),
        ),
    )
)
def test_reset_with_any_seed(env_id: str, seed: Any) -> None:
    env = cached_env(env_id, "torque")
    outcome = attempt("reset seed", lambda: env.reset(seed=seed), ("seed",))
    if outcome.error is None:
        check_observation(env.observation_space, outcome.value[0], f"seed {seed!r}")


# ----------------------------------------------------------------------------- 3. kwargs
#: String values tried for str/None kwargs. Not render_mode="human": it needs a display (a
#: RuntimeError at reset, tested in test_conformance).
STRING_POOL = [
    *CONTROL_MODES,
    "dense",
    "sparse",
    "joint",
    "task",
    "table",
    "wall",
    "ee",
    "front",
    "side",
    "rgb_array",
    "depth_array",
    "",
    "none",
    "TORQUE",
]


def kwarg_values(name: str, default: Any) -> st.SearchStrategy[Any]:
    """Values for one constructor kwarg: near its default, of its type, other types, junk."""
    junk = st.one_of(scalar, st.lists(any_float, max_size=8), arrays_of(shapes_near((7,))))
    if name == "xml_file":
        scene = Path(__file__).resolve().parents[1] / "arm_envs" / "assets"
        return st.one_of(
            st.sampled_from(
                [
                    None,
                    str(scene / "scene.xml"),
                    str(scene / "iiwa14.xml"),
                    "README.md",
                    "/nonexistent.xml",
                    str(scene),
                    "",
                ]
            ),
            junk,
        )
    if isinstance(default, bool):
        return mostly(st.booleans(), junk)
    if isinstance(default, int):
        return mostly(st.integers(1, 3 * max(default, 1)), st.one_of(st.integers(), junk))
    if isinstance(default, float):
        near = st.floats(0.0, 3.0 * max(default, 1.0))
        return mostly(near, st.one_of(any_float, st.integers(-2, 5), junk))
    if isinstance(default, str) or default is None:
        return mostly(
            st.one_of(st.sampled_from(STRING_POOL), st.just(default), vectors(7, 0, 1000)),
            st.one_of(
                st.dictionaries(
                    st.sampled_from(["distance", "azimuth", "foo"]), any_float, max_size=2
                ),
                vectors(7, -10, 1000),
                junk,
            ),
        )
    if isinstance(default, tuple):
        return mostly(
            st.lists(st.floats(0.0, 3.0), min_size=len(default), max_size=len(default)).map(tuple),
            st.one_of(st.lists(any_float, max_size=6).map(tuple), junk),
        )
    return junk


def kwargs_strategy(env_id: str) -> st.SearchStrategy[dict[str, Any]]:
    creator = load_env_creator(gym.spec(env_id).entry_point)
    parameters = inspect.signature(creator).parameters
    optional = {
        name: kwarg_values(name, p.default)
        for name, p in parameters.items()
        if p.default is not inspect.Parameter.empty
    }
    optional["not_a_kwarg"] = scalar
    return st.lists(st.sampled_from(sorted(optional)), unique=True, max_size=4).flatmap(
        lambda names: st.fixed_dictionaries({name: optional[name] for name in names})
    )


KWARG_UNCLEAR = (
    "truth value of an",
    "did not contain a loop",
    "int() argument must be",
    "argument should be a str",
    "float() argument must be",
    "could not convert",
    "invalid literal",
    "incompatible function arguments",
    "not supported between",
    "has no attribute",
    "expected str, bytes",
)


@pytest.mark.parametrize("env_id", list(ENV_IDS))
@examples(50)
@given(data=st.data())
def test_env_kwargs(env_id: str, data: st.DataObject) -> None:
    """Any kwargs: a clear error naming one of them, or an env that resets and steps finitely."""
    kwargs = data.draw(kwargs_strategy(env_id), label="kwargs")
    creator = load_env_creator(gym.spec(env_id).entry_point)
    names = tuple(kwargs) or ("kwarg",)
    frame_skip = kwargs.get("frame_skip")
    if (
        isinstance(frame_skip, (int, np.integer))
        and not isinstance(frame_skip, bool)
        and (frame_skip > 1000 and known_issue("kwarg-unvalidated", "env kwargs"))
    ):
        return  # frame_skip has no upper bound: a step of 2**40 substeps would hang
    if (
        "ee_site" in kwargs
        and kwargs["ee_site"] is None
        and (known_issue("ee-site-none-segfault", "env kwargs"))
    ):
        return  # a segmentation fault cannot be caught

    def known(error: BaseException) -> str | None:
        if isinstance(error, RuntimeError) and "could not sample" in str(error):
            return "runtime-error-infeasible-sampling"
        if isinstance(error, ZeroDivisionError):
            return "tiny-duration-zero-division"
        if any(text in str(error) for text in KWARG_UNCLEAR) or isinstance(error, AttributeError):
            return "kwarg-unclear-error"
        return None

    outcome = attempt(
        "env kwargs", lambda: creator(**kwargs), names, known=known, values=tuple(kwargs.values())
    )
    if outcome.error is not None:
        return
    env = gym.wrappers.TimeLimit(outcome.value, max_episode_steps=20)
    started = attempt("env kwargs (reset)", lambda: env.reset(seed=0), names, known=known)
    if started.error is not None:
        return
    check_observation(env.observation_space, started.value[0], f"kwargs {kwargs!r}")
    env.action_space.seed(0)
    for _ in range(5):
        stepped = attempt(
            "env kwargs (step)", lambda: env.step(env.action_space.sample()), names, known=known
        )
        if stepped.error is not None:
            break
        if check_step(env, stepped.value, f"kwargs {kwargs!r}"):
            record("env kwargs", "divergence")
            break
    env.close()


# ----------------------------------------------------------------------------- 4. IK
ARM = Arm.from_xml()
#: A second arm whose solver is used for other targets in between: results must not differ.
OTHER_ARM = Arm.from_xml()
CHECK_ARM = Arm.from_xml()
IK_ARGS = (
    "target",
    "q0",
    "posture",
    "orientation",
    "tol",
    "rot_tol",
    "max_iters",
    "damping",
    "max_step",
    "posture_gain",
    "restarts",
    "seed",
)


def rotations() -> st.SearchStrategy[np.ndarray]:
    def matrix(quat: np.ndarray) -> np.ndarray:
        import mujoco

        out = np.zeros(9)
        norm = np.linalg.norm(quat)
        mujoco.mju_quat2Mat(out, quat / norm if norm > 1e-6 else np.array([1.0, 0, 0, 0]))
        return out.reshape(3, 3)

    return hnp.arrays(np.float64, (4,), elements=st.floats(-1, 1)).map(matrix)


ik_junk = st.one_of(any_float, st.none(), st.booleans(), st.text(max_size=3), st.complex_numbers())
#: IK options: plausible and junk values. Counts are bounded: restarts=10**9 on an unreachable
#: target would run for as long as asked (a choice, not a hang).
IK_OPTIONS = {
    "tol": mostly(st.floats(1e-8, 1.0), st.one_of(st.integers(-1, 2), ik_junk)),
    "rot_tol": mostly(st.floats(1e-8, 1.0), st.one_of(st.integers(-1, 2), ik_junk)),
    "max_iters": mostly(st.integers(1, 2000), st.one_of(st.integers(-2, 0), ik_junk)),
    "damping": mostly(st.floats(1e-9, 10.0), st.one_of(st.integers(-1, 2), ik_junk)),
    "max_step": mostly(st.floats(1e-3, 10.0), st.one_of(st.integers(-1, 2), ik_junk)),
    "posture_gain": mostly(st.floats(1e-3, 10.0), st.one_of(st.integers(-1, 2), ik_junk)),
    "restarts": mostly(st.integers(0, 30), st.one_of(st.integers(-2, -1), ik_junk)),
    "seed": mostly(st.integers(), st.one_of(st.integers(0, 2**63 - 1).map(np.int64), ik_junk)),
}


@examples(150)
@given(
    target=mostly(vectors(3, -1.3, 1.5), any_value_of_shape((3,))),
    q0=mostly(st.one_of(st.none(), vectors(7, -3.2, 3.2)), any_value_of_shape((7,))),
    posture=mostly(st.sampled_from([None, COURSE_POSTURE]), any_value_of_shape((7,))),
    orientation=mostly(st.one_of(st.none(), rotations()), any_value_of_shape((3, 3))),
    options=st.fixed_dictionaries({}, optional=IK_OPTIONS),
    other=vectors(3, -1.0, 1.0),
)
def test_solve_ik_any_arguments(
    target: Any, q0: Any, posture: Any, orientation: Any, options: dict[str, Any], other: Any
) -> None:
    """Any arguments: a clear error naming one, or a solution within the limits whose reported
    residual is the true one, independent of what the arm solved before."""

    def solve(arm: Arm) -> Any:
        return solve_ik(arm, target, q0, posture, orientation=orientation, **options)

    solve_ik(OTHER_ARM, other, restarts=0)  # leave other state in the second arm's solver
    outcome = attempt("solve_ik", lambda: solve(ARM), IK_ARGS, known=is_overflow)
    if outcome.error is not None:
        return
    result = outcome.value
    if max_abs(target) > 1e150 and known_issue("ik-huge-target", "solve_ik"):
        return
    assert result.q.shape == (ARM.n,) and np.all(np.isfinite(result.q)), result
    assert ARM.within_limits(result.q), result
    position, _ = CHECK_ARM.fk(result.q)
    residual = math.hypot(*(np.asarray(target, np.float64) - position))  # no overflow at 1e300
    assert math.isfinite(result.error) and result.error >= 0
    assert math.isclose(result.error, residual, rel_tol=1e-9, abs_tol=1e-12), (result, residual)
    tol = float(options.get("tol", 1e-4))
    assert result.converged == (
        result.error <= tol
        and (orientation is None or result.rotation_error <= float(options.get("rot_tol", 1e-4)))
    ), result
    assert math.isnan(result.rotation_error) == (orientation is None), result
    assert isinstance(result.iterations, int) and result.iterations >= 0
    # The same call on another arm whose solver did something else gives the same answer.
    again = solve(OTHER_ARM)
    np.testing.assert_array_equal(again.q, result.q)


@examples(40)
@given(
    targets=mostly(
        st.integers(0, 5).flatmap(
            lambda n: vectors(3 * n, -1.0, 1.2).map(lambda v: v.reshape(-1, 3))
        ),
        any_value_of_shape((2, 3)),
    ),
    q0=mostly(
        st.one_of(st.none(), vectors(7, -2.0, 2.0)),
        st.one_of(
            vectors(14, -2.0, 2.0).map(lambda v: v.reshape(2, 7)), any_value_of_shape((2, 7))
        ),
    ),
)
def test_solve_ik_batch_matches_solve_ik(targets: Any, q0: Any) -> None:
    outcome = attempt(
        "solve_ik_batch",
        lambda: solve_ik_batch(ARM, targets, q0, restarts=2),
        ("targets", "q0"),
        known=lambda e: "ik-batch-ragged" if "setting an array element" in str(e) else None,
    )
    if outcome.error is not None:
        return
    batch = outcome.value
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", np.exceptions.ComplexWarning)
        rows = np.asarray(targets, np.float64).reshape(-1, 3)
        starts = None if q0 is None else np.broadcast_to(np.asarray(q0, np.float64), (len(rows), 7))
    for i in range(len(batch)):
        single = solve_ik(ARM, rows[i], None if starts is None else starts[i], restarts=2)
        np.testing.assert_array_equal(batch.q[i], single.q)
        assert batch.converged[i] == single.converged


# ----------------------------------------------------------------------------- 5. policies
def _policy_cases() -> tuple[list[tuple[str, tuple[str, str, str]]], list[str]]:
    """(policy, env case) pairs that make_policy accepts and that act on a valid observation;
    and the pairs that make_policy accepts but that fail on a valid observation."""
    cases, broken = [], []
    for name in policy_names():
        for case in ENV_CASES:
            env = cached_env(*case)
            try:
                policy = make_policy(name, env)
            except ValueError:
                continue
            try:
                policy.predict(env.reset(seed=0)[0])
            except Exception as error:
                broken.append(f"{name} on {case_id(case)}: {type(error).__name__}: {error}")
                continue
            cases.append((name, case))
    return cases, broken


POLICY_CASES, BROKEN_POLICY_CASES = _policy_cases()


def test_make_policy_only_accepts_envs_it_can_drive() -> None:
    """make_policy either rejects an env or acts on its observations (known issue for now)."""
    for _ in POLICY_CASES:
        record("make_policy(env)", "tried")
        record("make_policy(env)", "accepted")
    for _ in BROKEN_POLICY_CASES:
        record("make_policy(env)", "tried")
        if not known_issue("policy-env-mismatch", "make_policy(env)"):
            raise AssertionError("\n".join(BROKEN_POLICY_CASES))


@functools.cache
def cached_policy(name: str, case: tuple[str, str, str]) -> Any:
    return make_policy(name, cached_env(*case))


@functools.cache
def valid_observation(case: tuple[str, str, str]) -> Any:
    observation, _ = cached_env(*case).reset(seed=0)
    return observation


def observations(space: gym.Space, base: Any) -> st.SearchStrategy[Any]:
    """Valid observations, mutated in values, shapes, dtypes, keys and batching."""
    if isinstance(space, gym.spaces.Dict):
        entries = {key: observations(space[key], base[key]) for key in space.spaces}
        keys = list(space.spaces)
        return st.one_of(
            st.fixed_dictionaries(entries),
            st.fixed_dictionaries(entries),
            st.fixed_dictionaries(entries).flatmap(
                lambda d: st.sampled_from(keys).map(
                    lambda k: {x: v for x, v in d.items() if x != k}
                )
            ),
            st.fixed_dictionaries(entries).map(lambda d: {**d, "extra": np.zeros(2)}),
            st.integers(1, 3).map(lambda n: {k: np.stack([v] * n) for k, v in base.items()}),
            nested,
        )
    shape = space.shape
    nearby = hnp.arrays(np.float64, shape, elements=st.floats(-0.5, 0.5)).map(lambda d: base + d)
    perturbed = hnp.arrays(np.float64, shape, elements=any_float).map(
        lambda noise: np.where(np.isfinite(noise) & (np.abs(noise) < 1.0), base + noise, noise)
    )
    scaled = st.sampled_from([1e3, 1e10, 1e100, 1e200, -1e300]).map(lambda s: base * s)
    valid = st.one_of(
        st.just(base), nearby, st.just(base.tolist()), st.just(base.astype(np.float32))
    )
    junk = st.one_of(
        perturbed,
        scaled,
        in_shape_floats(shape),
        st.integers(1, 3).map(lambda n: np.stack([base] * n)),
        any_value_of_shape(shape),
    )
    return mostly(valid, junk)


def check_action(policy: Any, observation: Any, action: Any, context: str) -> None:
    space = policy.action_space
    action = np.asarray(action)
    rows = action.reshape(-1, *space.shape) if action.shape != space.shape else action[None]
    if not np.all(np.isfinite(rows)):
        if max_abs(observation) > 1e150 and known_issue("policy-huge-observation", "predict"):
            return
        raise AssertionError(f"{context}: non-finite action {action}")
    for row in rows:
        assert space.contains(row.astype(space.dtype)), f"{context}: {row} not in {space}"


@pytest.mark.parametrize(
    ("name", "case"), POLICY_CASES, ids=[f"{n}-{case_id(c)}" for n, c in POLICY_CASES]
)
@examples(15)
@given(data=st.data())
def test_policy_predict_any_observation(
    name: str, case: tuple[str, str, str], data: st.DataObject
) -> None:
    """Any observation: a clear error naming it, or a finite action in the action space."""
    policy = cached_policy(name, case)
    policy.reset()  # each example on its own (see the recovery check below)
    space = policy.observation_space
    observation = data.draw(observations(space, valid_observation(case)), label="observation")
    episode_start = data.draw(
        st.one_of(st.none(), st.booleans(), hnp.arrays(np.bool_, st.integers(0, 3))),
        label="episode_start",
    )
    keys = tuple(space.spaces) if isinstance(space, gym.spaces.Dict) else ()

    def known(error: BaseException) -> str | None:
        if isinstance(error, np.linalg.LinAlgError):
            return "osc-singular"
        unclear = "setting an array element with a sequence" in str(error)
        unclear = unclear or isinstance(error, UnicodeDecodeError)
        return "predict-unclear-error" if unclear else None

    outcome = attempt(
        "predict",
        lambda: policy.predict(observation, episode_start=episode_start, deterministic=True),
        ("observation", "episode_start", *keys),
        known=known,
    )
    if outcome.error is None:
        action, _ = outcome.value
        check_action(policy, observation, action, f"{name} on {observation!r}")
    # Whatever came before, a new episode from a valid observation acts finitely. (Without
    # episode_start, an extreme observation can leave NaN in the plan: policy-huge-observation.)
    valid = valid_observation(case)
    action, _ = policy.predict(valid, episode_start=np.array([True]))
    check_action(policy, valid, action, f"{name} on a new episode after {observation!r}")


# ----------------------------------------------------------------------------- 6. configs
def gain_names(name: str) -> list[str]:
    cls, fixed = CLASSICAL_POLICIES[name]
    parameters = inspect.signature(cls.__init__).parameters
    return [p for p in parameters if p not in ("self", "env", *fixed)]


ALL_GAINS = sorted({gain for name in policy_names() for gain in gain_names(name)})
gain_value = mostly(
    st.one_of(
        st.floats(0.01, 500.0),
        st.integers(1, 500),
        st.just("course"),
        st.lists(st.floats(0.01, 200.0), min_size=7, max_size=7),
    ),
    st.one_of(
        st.integers(-5, 0),
        any_float,
        st.just("abc"),
        st.lists(st.floats(0.0, 200.0), min_size=1, max_size=8),
        st.none(),
        st.booleans(),
    ),
)
yaml_tokens = st.sampled_from(
    [
        *policy_names(),
        *ALL_GAINS,
        "env",
        *ENV_IDS,
        ":",
        ": ",
        " ",
        "\n",
        "  ",
        "- ",
        "[",
        "]",
        "{",
        "}",
        ",",
        "1",
        "-3.5",
        ".nan",
        ".inf",
        "1e3",
        "0x1F",
        "~",
        "null",
        "true",
        "&a ",
        "*a",
        "? ",
        "'",
        '"',
        "#",
        "!!float ",
        "!!int ",
        "!!str ",
        "!!binary ",
        "!!set ",
        "!!timestamp ",
        "2020-01-01",
        "2020-13-45",
        "course",
        "\t",
        "---",
        "...",
    ]
)
yaml_structured = st.dictionaries(
    st.one_of(st.sampled_from(policy_names()), st.text(max_size=5), st.integers()),
    st.one_of(
        st.none(),
        st.dictionaries(
            st.one_of(st.sampled_from([*ALL_GAINS, "env"]), st.text(max_size=4)),
            gain_value,
            max_size=4,
        ),
        st.fixed_dictionaries(
            {
                "env": st.dictionaries(
                    st.sampled_from([*ENV_IDS, "Nope-v0"]),
                    st.dictionaries(st.sampled_from(ALL_GAINS), gain_value, max_size=3),
                    max_size=2,
                )
            }
        ),
        gain_value,
    ),
    max_size=4,
).map(lambda d: yaml.safe_dump(d, allow_unicode=True, sort_keys=False))
yaml_text = st.one_of(
    yaml_structured,
    yaml_structured,
    st.text(max_size=80),
    st.lists(yaml_tokens, max_size=30).map("".join),
)


def config_known(path: Path, names: tuple[str, ...]) -> Callable[[BaseException], str | None]:
    """Open issue: errors from inside PyYAML / dict() / sorted() that do not name the file."""

    def known(error: BaseException) -> str | None:
        if isinstance(error, ConfigError) or names_input(error, names):
            return None
        return "config-unclear-error"

    return known


def write_config(directory: str, content: str | bytes) -> Path:
    path = Path(directory) / "config.yaml"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    return path


@examples(250)
@given(content=st.one_of(yaml_text, st.binary(max_size=60), st.just("[" * 3000)))
def test_load_yaml_any_text(content: str | bytes) -> None:
    """Any file content: a mapping, or a ConfigError naming the file."""
    with tempfile.TemporaryDirectory() as directory:
        path = write_config(directory, content)
        outcome = attempt(
            "load_yaml",
            lambda: load_yaml(path),
            (str(path),),
            known=config_known(path, (str(path),)),
        )
        if outcome.error is None:
            assert isinstance(outcome.value, dict)


@examples(120)
@given(content=yaml_text, name=st.sampled_from(policy_names()))
def test_make_policy_any_config(content: str, name: str) -> None:
    """Any config file: a policy that acts finitely, or an error naming the file or a gain."""
    env = cached_env("ArmReach-v0", "torque")
    with tempfile.TemporaryDirectory() as directory:
        path = write_config(directory, content)
        names = (str(path), *(f"'{gain}'" for gain in ALL_GAINS))
        outcome = attempt(
            "make_policy(config=)",
            lambda: make_policy(name, env, config=path),
            names,
            known=config_known(path, names),
        )
    if outcome.error is None:
        observation = valid_observation(("ArmReach-v0", "torque", ""))
        policy = outcome.value
        policy.reset()
        action, _ = policy.predict(observation)
        check_action(policy, observation, action, f"{name} with config {content!r}")


@pytest.mark.parametrize("name", policy_names())
@examples(25)
@given(data=st.data())
def test_make_policy_any_gains(name: str, data: st.DataObject) -> None:
    """Any gains as keyword arguments: an error naming one, or a policy that acts finitely."""
    env = cached_env("ArmReach-v0", "torque")
    gains = data.draw(
        st.dictionaries(
            mostly(st.sampled_from(gain_names(name)), st.sampled_from(ALL_GAINS)),
            mostly(gain_value, any_value_of_shape((7,))),
            max_size=3,
        ),
        label="gains",
    )

    def known(error: BaseException) -> str | None:
        unclear = ("could not convert", "argument must be", "setting an array element")
        return "gain-unclear-error" if any(text in str(error) for text in unclear) else None

    outcome = attempt(
        "make_policy(**gains)",
        lambda: make_policy(name, env, **gains),
        (*gains, "gain"),
        known=known,
    )
    if outcome.error is None:
        observation = valid_observation(("ArmReach-v0", "torque", ""))
        policy = outcome.value
        for _ in range(3):
            action, _ = policy.predict(observation)
            if not np.all(np.isfinite(action)) and known_issue("gain-nan-action", "predict(gains)"):
                break
            check_action(policy, observation, action, f"{name} with gains {gains!r}")
