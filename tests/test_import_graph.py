"""Imports inside `arm_envs` and `baselines` go one way: no module imports itself through others.

The graph is read from the source with `ast`, not by importing it, and holds every import a
module can run: at the top, inside functions (deferred), under `if TYPE_CHECKING:`, and
`importlib.import_module("literal")`. A deferred import is allowed (torch, SB3 and matplotlib
are kept off `import baselines` that way) but it must not close a loop, because a loop that only
a deferred import keeps open breaks as soon as someone moves that import to the top.

`python tests/test_import_graph.py` prints the graph.
"""

from __future__ import annotations

import ast
import importlib
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("arm_envs", "baselines")


def module_files(root: Path = ROOT, packages: tuple[str, ...] = PACKAGES) -> dict[str, Path]:
    """Dotted module name -> source file, for every .py file of `packages` under `root`."""
    modules = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            modules[".".join(parts)] = path
    return modules


def imported_modules(tree: ast.Module, module: str, modules: dict[str, Path]) -> set[str]:
    """The modules of ours (keys of `modules`) that the code of `module` imports.

    `from X import y` names the module X.y where there is one, else X (y is then a name defined
    in X). The implicit import of a module's parent packages is left out: Python runs a
    package's __init__ before any of its modules, so counting it would make every package a loop.
    """
    is_package = modules[module].name == "__init__.py"
    names: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.extend(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: from the module's package, up level - 1 more
                package = module.split(".") if is_package else module.split(".")[:-1]
                base = ".".join(package[: len(package) - node.level + 1])
                source = f"{base}.{node.module}" if node.module else base
            else:
                source = node.module or ""
            for alias in node.names:
                submodule = f"{source}.{alias.name}"
                names.append(submodule if submodule in modules else source)
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            names.append(node.args[0].value)
    found = {_resolve(name, modules) for name in names}
    return {target for target in found if target is not None and target != module}


def _resolve(name: str, modules: dict[str, Path]) -> str | None:
    """The module of ours that importing `name` runs last: its longest known prefix, else None."""
    parts = name.split(".")
    while parts:
        candidate = ".".join(parts)
        if candidate in modules:
            return candidate
        parts.pop()
    return None


def import_graph(modules: dict[str, Path] | None = None) -> dict[str, set[str]]:
    """Module -> the modules of ours it imports (see `imported_modules`)."""
    modules = module_files() if modules is None else modules
    return {
        module: imported_modules(
            ast.parse(path.read_text(encoding="utf-8"), filename=str(path)), module, modules
        )
        for module, path in modules.items()
    }


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for successor in sorted(graph.get(node, ())):
            if successor not in index:
                visit(successor)
                low[node] = min(low[node], low[successor])
            elif successor in on_stack:
                low[node] = min(low[node], index[successor])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def format_graph(graph: dict[str, set[str]], prefix: str = "") -> str:
    """One line per module of `prefix`: `module -> imported, ...`."""
    return "\n".join(
        f"{module} -> {', '.join(sorted(targets)) or '(nothing of ours)'}"
        for module, targets in sorted(graph.items())
        if module.startswith(prefix)
    )


# ------------------------------------------------------------------------------- tests
def test_the_graph_sees_deferred_and_relative_imports(tmp_path: Path) -> None:
    package = tmp_path / "pkg"
    (package / "sub").mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "a.py").write_text("def f():\n    from pkg import b\n")
    (package / "b.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .sub import c\n"
    )
    (package / "sub" / "__init__.py").write_text("from . import c\n")
    (package / "sub" / "c.py").write_text(
        "import importlib\nimportlib.import_module('pkg.a')\nfrom ..b import thing\n"
    )
    graph = import_graph(module_files(tmp_path, ("pkg",)))
    assert graph == {
        "pkg": set(),
        "pkg.a": {"pkg.b"},
        "pkg.b": {"pkg.sub.c"},
        "pkg.sub": {"pkg.sub.c"},
        "pkg.sub.c": {"pkg.a", "pkg.b"},
    }
    assert cycles(graph) == [["pkg.a", "pkg.b", "pkg.sub.c"]]


def test_no_import_cycles_in_arm_envs() -> None:
    graph = import_graph()
    assert [c for c in cycles(graph) if c[0].startswith("arm_envs")] == []


def test_no_import_cycles_in_baselines() -> None:
    graph = import_graph()
    assert [c for c in cycles(graph) if c[0].startswith("baselines")] == []


def test_arm_envs_does_not_import_baselines() -> None:
    graph = import_graph()
    reaching = {
        module: sorted(t for t in targets if t.startswith("baselines"))
        for module, targets in graph.items()
        if module.startswith("arm_envs")
    }
    assert {module: targets for module, targets in reaching.items() if targets} == {}


#: (the module names were imported from before the split, the module defining them now): names
MOVED = {
    ("baselines.rl.training", "baselines.rl.zoo_config"): (
        "ALLOWED_NAMES",
        "RunConfig",
        "load_config_file",
        "load_run_config",
        "parse_entry",
        "parse_zoo_value",
    ),
    ("baselines.rl.training", "baselines.rl.callbacks"): (
        "AtomicCheckpointCallback",
        "LearningCurveCallback",
        "ProgressFileCallback",
        "RunClock",
        "read_progress_file",
    ),
    ("baselines.rl.training", "baselines.rl.curves"): (
        "first_reaching",
        "plot_learning_curve",
        "read_curve",
        "write_curve",
    ),
    ("baselines.rl.training", "baselines.rundir"): ("atomic_write", "remove_stale_temporaries"),
    ("baselines.rl.export", "baselines.rundir"): ("AgentLoadError",),
    ("baselines.rl.agents", "baselines.rundir"): (
        "AgentLoadError",
        "read_latest_checkpoint",
        "resolve_agent_path",
    ),
    ("baselines.rl", "baselines.rl.agents"): ("ALGOS", "SB3Agent", "load_agent"),
    ("baselines.rl", "baselines.rundir"): ("AgentLoadError",),
    ("baselines.evaluate", "baselines.rollout"): ("EpisodeTrace", "run_episode"),
    ("baselines.evaluate", "baselines.rundir"): ("trained_env_kwargs",),
    ("baselines.compare", "baselines.output_names"): ("entry_slug",),
}


@pytest.mark.parametrize(
    ("old", "name", "new"),
    [(old, name, new) for (old, new), names in MOVED.items() for name in names],
)
def test_a_moved_name_is_still_importable_from_where_it_was(old: str, name: str, new: str) -> None:
    if old.startswith("baselines.rl"):
        pytest.importorskip("stable_baselines3")
    defined = getattr(importlib.import_module(new), name)
    assert getattr(importlib.import_module(old), name) is defined


if __name__ == "__main__":
    graph = import_graph()
    print(format_graph(graph, sys.argv[1] if len(sys.argv) > 1 else ""))
    for cycle in cycles(graph):
        print("cycle:", " <-> ".join(cycle))
