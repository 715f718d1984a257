"""docs/benchmarks.md, made from a run_all run: the prose of docs_template.md around tables and
figures taken from the benchmarks' JSON (benchmarks/common.py's schema), nothing typed in.

run_all calls `render(info, targets, results, targets_table)`; every `${name}` of the template
is filled by `fields` (a name the template has and `fields` lacks is an error, not a blank).
A benchmark whose JSON is missing or refused gets a line saying so in place of its table, and
its figures in the prose read "n/a", so that a partial run still makes a page that says what it
lacks.
"""

from __future__ import annotations

import string
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import common

TEMPLATE = Path(__file__).resolve().parent / "docs_template.md"
#: The run's fields that run_all keeps in results.json and the page reads.
INFO_FIELDS = ("date", "machine", "mink", "seconds", "command", "quick", "only")
NOT_MEASURED = "n/a"

Row = Mapping[str, Any]
Column = tuple[str, Callable[[Row], str]]


class UnusableError(Exception):
    """A benchmark's JSON is missing or refused, or lacks what a figure needs."""


# =============================================================================== text
def shown_command(command: Sequence[str]) -> str:
    """`command` as a reader would type it: `python` for the interpreter, paths in the
    repository relative to it."""
    shown = []
    for i, part in enumerate(command):
        if i == 0 and (part == sys.executable or Path(part).name.startswith("python")):
            shown.append("python")
            continue
        path = Path(part)
        if path.is_absolute() and path.is_relative_to(common.REPO_ROOT):
            part = str(path.relative_to(common.REPO_ROOT))
        shown.append(part)
    return " ".join(shown)


def run_sentence(info: Mapping[str, Any]) -> str:
    quick = " (--quick: a smoke run, too short to judge the targets by)" if info["quick"] else ""
    return f"Date: {info['date']}; total {info['seconds']:.0f} s{quick}."


def machine_sentence(info: Mapping[str, Any]) -> str:
    machine = info["machine"]
    versions = ", ".join(f"{k} {v}" for k, v in machine["versions"].items() if v)
    dirty = " with uncommitted changes" if machine["git_dirty"] else ""
    load = ", ".join(f"{x:.2f}" for x in machine["load_average"])
    return (
        f"Machine: {machine['cpu_count']} CPUs, load average {load} at the start; "
        f"Python {machine['python']}, {versions}; commit {machine['git_commit']}{dirty}. "
        f"mink: {info['mink']}."
    )


def load_sentence(info: Mapping[str, Any], results: Mapping[str, Any]) -> str:
    """The 1-minute load average at each benchmark's end (its JSON's machine), and a caution
    where it (or the start's) exceeds the CPUs: other processes then shared them."""
    ends = {
        name: data["machine"]["load_average"][0]
        for name, data in results.items()
        if isinstance(data, Mapping) and common.schema_problem(data, name) is None
    }
    if not ends:
        return ""
    cpus = info["machine"]["cpu_count"] or 1
    peak = max([info["machine"]["load_average"][0], *ends.values()])
    sentence = "Load average (1 min) at each benchmark's end: " + ", ".join(
        f"{name} {load:.2f}" for name, load in ends.items()
    )
    if peak <= cpus:
        return sentence + "."
    return (
        f"{sentence}. **The machine was busy during this run** (load up to {peak:.1f} on "
        f"{cpus} CPUs: other processes shared them), so its figures are disturbed; rerun "
        "`make bench` on a quiet machine before reading them closely."
    )


# =============================================================================== tables
def number(fmt: str, key: str) -> Callable[[Row], str]:
    """A cell: `row[key]` formatted, "-" where it is absent or not a number."""

    def cell(row: Row) -> str:
        value = row.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return "-"
        return fmt.format(value)

    return cell


def text(key: str) -> Callable[[Row], str]:
    return lambda row: str(row.get(key, "-"))


def computed(fmt: str, value: Callable[[Row], float]) -> Callable[[Row], str]:
    """A cell: `value(row)` formatted, "-" where the row lacks what it needs."""

    def cell(row: Row) -> str:
        try:
            return fmt.format(value(row))
        except (KeyError, TypeError, ValueError, ZeroDivisionError):
            return "-"

    return cell


def ratio(fmt: str, top: str, bottom: str) -> Callable[[Row], str]:
    """A cell: row[top] / row[bottom], formatted."""
    return computed(fmt, lambda row: row[top] / row[bottom])


def table(rows: Sequence[Row], columns: Sequence[Column]) -> str:
    return common.markdown_table(
        [header for header, _ in columns], [[cell(row) for _, cell in columns] for row in rows]
    )


def usable(results: Mapping[str, Any], name: str) -> Mapping[str, Any]:
    data = results.get(name)
    if data is None:
        raise UnusableError(f"no JSON from {name} (it did not run, failed, or wrote bad JSON)")
    problem = common.schema_problem(data, name)
    if problem:
        raise UnusableError(f"{name}.json refused: {problem}")
    if not data["rows"]:
        errors = "".join(f"; {part}: {error}" for part, error in data["errors"].items())
        raise UnusableError(f"{name}: no rows{errors}")
    return data


def env_table(results: Mapping[str, Any]) -> str:
    columns: list[Column] = [
        ("env", text("env")),
        ("mode", text("mode")),
        ("raw mj_step (us/step)", number("{:.1f}", "raw_mj_step_us")),
        ("env.step (us)", number("{:.1f}", "env_step_us")),
        ("wrapped step (us)", number("{:.1f}", "wrapped_step_us")),
        ("overhead (us)", number("{:.1f}", "overhead_us")),
        ("the env's MuJoCo calls, a substep per call (us)", number("{:.1f}", "mujoco_calls_us")),
        ("Python alone (us)", number("{:.1f}", "python_us")),
        ("env steps/s", number("{:.0f}", "env_steps_per_s")),
        ("raw steps/s", number("{:.0f}", "raw_steps_per_s")),
        ("reset (us)", number("{:.0f}", "reset_us")),
    ]
    return table(usable(results, "env")["rows"], columns)


def vector_table(results: Mapping[str, Any]) -> str:
    columns: list[Column] = [
        ("env", lambda row: f"{row.get('env', '?')} ({row.get('env_id', '?')})"),
        ("N", text("num_envs")),
        ("threads", text("threads")),
        ("ceiling (batch rollout)", number("{:.0f}", "ceiling")),
        ("native", number("{:.0f}", "native")),
        ("native / ceiling", ratio("{:.2f}", "native", "ceiling")),
        ("SyncVectorEnv", number("{:.0f}", "sync")),
        ("native / sync", ratio("{:.2f}", "native", "sync")),
        ("AsyncVectorEnv, 2 workers", number("{:.0f}", "async2")),
        ("native / async(2)", ratio("{:.2f}", "native", "async2")),
    ]
    return table(usable(results, "vector")["rows"], columns)


def ik_table(results: Mapping[str, Any]) -> str:
    data = usable(results, "ik")
    ratios = data["values"].get("ratios") or {}
    columns: list[Column] = [
        ("method", text("method")),
        ("success", computed("{:.1f} %", lambda row: 100 * row["success"])),
        ("all within limits", lambda row: "yes" if row.get("within_limits") else "NO"),
        ("median ms", number("{:.3f}", "median_ms")),
        ("p95 ms", number("{:.3f}", "p95_ms")),
        ("mean ms", number("{:.3f}", "mean_ms")),
        ("median iterations", number("{:.0f}", "median_iterations")),
        (
            "mink median / ours",
            lambda row: f"{ratios[row['method']]:.1f}x" if row.get("method") in ratios else "",
        ),
    ]
    return table(data["rows"], columns)


def ik_note(results: Mapping[str, Any]) -> str:
    values = usable(results, "ik")["values"]
    same = {True: "yes", False: "NO"}.get(values.get("batch_equals_single"), NOT_MEASURED)
    plain = number("{:.3f} rad", "posture_distance_plain")(values)
    nullspace = number("{:.3f} rad", "posture_distance_nullspace")(values)
    return (
        f"Mean distance of the solutions to COURSE_POSTURE: plain {plain}, nullspace "
        f"{nullspace}. The batch gives the single solves' solutions: {same}. "
        f"mink: {values.get('mink', NOT_MEASURED)}."
    )


def policies_table(results: Mapping[str, Any]) -> str:
    def env(row: Row) -> str:
        kwargs = row.get("env_kwargs") or {}
        return str(row.get("env", "?")) + "".join(f" {k}={v}" for k, v in kwargs.items())

    columns: list[Column] = [
        ("policy", text("policy")),
        ("env", env),
        ("single predict (us)", number("{:.1f}", "single_us")),
        ("batched (us per row)", number("{:.1f}", "batched_per_row_us")),
        ("batched / single", number("{:.2f}", "batched_over_single")),
    ]
    return table(usable(results, "policies")["rows"], columns)


def scaling_tables(results: Mapping[str, Any]) -> str:
    data = usable(results, "scaling")
    values, tables = data["values"], data["tables"]
    threads = [str(t) for t in values.get("threads") or []]

    def ceiling(t: str) -> Callable[[Row], str]:
        return computed("{:.0f}", lambda row: row["ceiling"][t])

    def of_ceiling(t: str) -> Callable[[Row], str]:
        return computed("{:.2f}", lambda row: row["native"] / row["ceiling"][t])

    env_columns: list[Column] = [("N", text("num_envs"))]
    env_columns += [(f"ceiling, {t} thread(s)", ceiling(t)) for t in threads]
    env_columns += [("native (one thread)", number("{:.0f}", "native"))]
    env_columns += [(f"native / ceiling T={t}", of_ceiling(t)) for t in threads]
    parts = [
        f"(a) Env steps/s (total over N envs), {values.get('env_id')}, "
        f"{values.get('control_mode')} mode:",
        "",
        table(data["rows"], env_columns),
    ]
    batch_columns: list[Column] = [
        ("batch size N", text("batch_size")),
        ("calls", text("calls")),
        ("solves/s", number("{:.0f}", "solves_per_s")),
        ("us per solve", computed("{:.1f}", lambda row: 1e6 / row["solves_per_s"])),
        ("success", computed("{:.1f} %", lambda row: 100 * row["success"])),
    ]
    worker_columns: list[Column] = [
        ("parallel", text("kind")),
        ("workers", text("workers")),
        ("solves/s", number("{:.0f}", "solves_per_s")),
    ]
    eval_columns: list[Column] = [
        ("policy", text("policy")),
        ("loop", text("loop")),
        ("N envs", text("num_envs")),
        ("episodes", text("episodes")),
        ("episodes/s", number("{:.1f}", "episodes_per_s")),
    ]
    for title, name, columns in (
        (
            f"(b) IK solves/s, {values.get('ik_method')}, {values.get('ik_targets')} targets, by "
            "batch size:",
            "ik_batch",
            batch_columns,
        ),
        ("(b) The same targets over workers:", "ik_workers", worker_columns),
        ("(c) Evaluation episodes/s (150 steps an episode):", "evaluation", eval_columns),
    ):
        rows = tables.get(name) or []
        error = data["errors"].get("ik" if name.startswith("ik") else name)
        body = table(rows, columns) if rows else f"*Not measured: {error or 'no rows'}.*"
        parts += ["", title, "", body]
    return "\n".join(parts)


def render_table(results: Mapping[str, Any]) -> str:
    rows = usable(results, "render")["rows"]
    by_key = {(r.get("env"), r.get("case"), r.get("width"), r.get("height")): r for r in rows}

    def other(case: str, field: str, fmt: str) -> Callable[[Row], str]:
        def cell(row: Row) -> str:
            found = by_key.get((row.get("env"), case, row.get("width"), row.get("height")))
            return "-" if found is None else number(fmt, field)(found)

        return cell

    median, fastest = number("{:.1f}", "ms_per_frame"), number("{:.1f}", "ms_min")
    columns: list[Column] = [
        ("size", lambda row: f"{row.get('width')}x{row.get('height')}"),
        ("env", text("env")),
        (
            "scene ms/frame (fastest round)",
            lambda row: f"{median(row)} ({fastest(row)})",
        ),
        ("clip ms/frame", other("clip", "ms_per_frame", "{:.1f}")),
        ("before issue 19", other("before", "ms_per_frame", "{:.1f}")),
        ("speed-up: scene", number("{:.1f}x", "speedup")),
        ("speed-up: clip", other("clip", "speedup", "{:.1f}x")),
        ("scene / Reacher-v5", number("{:.2f}", "over_reacher")),
        ("first frame (ms)", number("{:.0f}", "first_frame_ms")),
    ]
    return table([r for r in rows if r.get("case") == "scene"], columns)


# =============================================================================== figures
def span(values: Sequence[float], fmt: str, unit: str = "") -> str:
    """ "low-high unit" (or one value) of `values`."""
    if not values:
        raise UnusableError("no values")
    low, high = fmt.format(min(values)), fmt.format(max(values))
    return f"{low}{unit}" if low == high else f"{low}-{high}{unit}"


def ours_torque(results: Mapping[str, Any]) -> list[Row]:
    rows = usable(results, "env")["rows"]
    return [r for r in rows if r.get("mode") == "torque" and r.get("env") != "Reacher-v5"]


def at_16(results: Mapping[str, Any]) -> list[Row]:
    return [r for r in usable(results, "vector")["rows"] if r.get("num_envs") == 16]


def figures(results: Mapping[str, Any]) -> dict[str, Callable[[], str]]:
    """The prose's figures, each computed on demand (a missing one reads NOT_MEASURED)."""

    def reacher() -> str:
        row = next(r for r in usable(results, "env")["rows"] if r.get("env") == "Reacher-v5")
        return f"{row['overhead_us']:.0f} us"

    def policy_max() -> str:
        rows = usable(results, "policies")["rows"]
        row = max(rows, key=lambda r: r["single_us"])
        return f"{row['single_us']:.0f} us ({row['policy']} on {row['env']})"

    def env(field: str) -> Callable[[], str]:
        return lambda: span([r[field] for r in ours_torque(results)], "{:.0f}", " us")

    return {
        "env_overhead": env("overhead_us"),
        "env_python": env("python_us"),
        "reacher_overhead": reacher,
        "vector_of_ceiling": lambda: span(
            [r["native"] / r["ceiling"] for r in at_16(results)], "{:.2f}"
        ),
        "vector_over_sync": lambda: span(
            [r["native"] / r["sync"] for r in at_16(results)], "{:.1f}", "x"
        ),
        "policy_max": policy_max,
    }


def missed(targets: Sequence[Any]) -> str:
    """Which targets (their numbers) are not met, in words."""
    numbers = list(dict.fromkeys(t.target.split(".")[0] for t in targets if t.status == "not met"))
    if not numbers:
        return "all met in this run nonetheless"
    listed = numbers[0] if len(numbers) == 1 else ", ".join(numbers[:-1]) + " and " + numbers[-1]
    return f"{listed} not met in this run"


# =============================================================================== the page
def attempt(make: Callable[[], str], missing: Callable[[str], str]) -> str:
    try:
        return make()
    except (UnusableError, KeyError, TypeError, ValueError, ZeroDivisionError, StopIteration) as e:
        return missing(str(e) or type(e).__name__)


def fields(
    info: Mapping[str, Any],
    targets: Sequence[Any],
    results: Mapping[str, Any],
    targets_table: str,
) -> dict[str, str]:
    """Every ${name} of the template."""
    counts = {s: sum(t.status == s for t in targets) for s in ("met", "not met", "missing")}
    out = {
        "generated": (
            "*Generated by benchmarks/run_all.py from the JSON of the run below; do not edit: "
            "the prose is benchmarks/docs_template.md, the tables benchmarks/docs_page.py.*"
        ),
        "command": shown_command(info["command"]),
        "run": run_sentence(info),
        "machine": machine_sentence(info),
        "load": load_sentence(info, results),
        "targets_counts": (
            f"{counts['met']} met, {counts['not met']} not met, {counts['missing']} missing."
        ),
        "targets_table": targets_table,
        "missed": missed(targets),
    }
    for name, make in figures(results).items():
        out[name] = attempt(make, lambda _: NOT_MEASURED)
    makers = {
        "env_table": env_table,
        "vector_table": vector_table,
        "ik_table": ik_table,
        "ik_note": ik_note,
        "policies_table": policies_table,
        "scaling_tables": scaling_tables,
        "render_table": render_table,
    }
    for name, make_table in makers.items():
        out[name] = attempt(
            lambda make_table=make_table: make_table(results),  # type: ignore[misc]  # (mypy cannot type a lambda's default arguments)
            lambda why: f"*Not measured in this run: {why}.*",
        )
    for name in ("env", "vector", "ik", "policies", "scaling", "render"):
        data = results.get(name)
        command = data.get("command") if isinstance(data, Mapping) else None
        out[f"{name}_command"] = shown_command(command) if command else f"(no {name} run)"
    return out


def render(
    info: Mapping[str, Any],
    targets: Sequence[Any],
    results: Mapping[str, Any],
    targets_table: str,
    template: Path = TEMPLATE,
) -> str:
    """The docs page: the template (less its leading comment) with every field filled in."""
    source = template.read_text()
    if source.startswith("<!--"):
        source = source[source.index("-->") + 3 :].lstrip("\n")
    page = string.Template(source).substitute(fields(info, targets, results, targets_table))
    return page.rstrip("\n") + "\n"
