"""The package's import graph: no circles, layers that import downwards only, small modules.

The layers (docs/architecture.md), lowest first; a module may import from its own layer and
the layers below it, never above::

    base        errors, version, seeding, pretrained
    sim         physics, core, observation, outcome, scenario*, policies
    envs        parallel, single_agent, vec_env, shared_policy, wrappers, info, rendering;
                the adapters torchrl and rllib (optional extras)
    records     run_record, policy_zip, policy_file
    evaluation  stats, controllers, engine, workers, reference, summary, multi_agent, files,
                report, and the rare-event, oracle and distributed modules
    training    hyperparams, envs, monitor, trainer, mappo
    viz         figures, gif
    cli         one module per command; docgen; the package's __init__ (the public names)
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "acas_marl"

LAYERS: dict[str, int] = {
    "acas_marl.errors": 0,
    "acas_marl.version": 0,
    "acas_marl.seeding": 0,
    "acas_marl.pretrained": 0,
    "acas_marl.sim": 1,
    "acas_marl.envs": 2,
    "acas_marl.torchrl": 2,  # env adapters for other RL libraries (optional extras)
    "acas_marl.rllib": 2,
    "acas_marl.run_record": 3,
    "acas_marl.policy_file": 3,
    "acas_marl.policy_zip": 3,
    "acas_marl.evaluation": 4,
    "acas_marl.training": 5,
    "acas_marl.viz": 6,
    "acas_marl.cli": 7,
    "acas_marl.docgen": 7,
    "acas_marl.__main__": 7,
    "acas_marl": 7,  # the package's __init__: the public names users import
}
#: Only the compiled core may exceed this many lines (its kernels are one loop each).
MAX_LINES = 500
LONG_ALLOWED = {"acas_marl.sim.core"}


def _modules() -> dict[str, Path]:
    out = {}
    for f in sorted(PACKAGE.rglob("*.py")):
        parts = f.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = f
    return out


def _layer(module: str) -> int:
    best = max((k for k in LAYERS if module == k or module.startswith(k + ".")), key=len)
    return LAYERS[best]


def _imports(path: Path, modules: dict[str, Path]) -> set[str]:
    """acas_marl modules imported by ``path`` (anywhere in the file)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.split(".")[0] != "acas_marl":
                continue
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                out.add(sub if sub in modules else node.module)
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "acas_marl"}
    return out


def test_every_module_has_a_layer() -> None:
    for name in _modules():
        assert _layer(name) >= 0, name


def test_no_import_circle() -> None:
    mods = _modules()
    graph = {m: _imports(f, mods) & set(mods) for m, f in mods.items()}
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []

    def visit(u: str) -> None:
        state[u] = 1
        stack.append(u)
        for v in sorted(graph[u]):
            if state.get(v) == 1:
                raise AssertionError("import circle: " + " -> ".join([*stack[stack.index(v):], v]))
            if v not in state:
                visit(v)
        stack.pop()
        state[u] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_layers_import_downwards_only() -> None:
    mods = _modules()
    bad = [
        f"{m} (layer {_layer(m)}) imports {t} (layer {_layer(t)})"
        for m, f in mods.items()
        for t in sorted(_imports(f, mods))
        if _layer(t) > _layer(m)
    ]
    assert not bad, "\n".join(bad)


def test_modules_are_small() -> None:
    long = {
        m: n
        for m, f in _modules().items()
        if (n := len(f.read_text().splitlines())) > MAX_LINES and m not in LONG_ALLOWED
    }
    assert not long, long


def test_the_checks_can_fail(tmp_path: Path) -> None:
    """The circle and layer checks see an upward import (a guard against a silent parser)."""
    f = tmp_path / "x.py"
    f.write_text("from acas_marl.cli import main\nimport acas_marl.viz.figures\n")
    mods = _modules()
    found = _imports(f, mods)
    assert found == {"acas_marl.cli", "acas_marl.viz.figures"}
    assert max(_layer(t) for t in found) > _layer("acas_marl.sim.core")
