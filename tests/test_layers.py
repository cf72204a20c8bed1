"""The layer rule: quad_env ← baselines ← agents ← experiments; nothing imports upward."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("quad_env", "baselines", "agents", "experiments")


def _imports(path: Path) -> set[str]:
    """Top-level package names a module imports (anywhere in it, functions included)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("package", LAYERS)
def test_no_package_imports_a_layer_above_it(package):
    above = set(LAYERS[LAYERS.index(package) + 1:])
    offenders = {str(p.relative_to(ROOT)): sorted(_imports(p) & above)
                 for p in sorted((ROOT / package).rglob("*.py")) if _imports(p) & above}
    assert not offenders, offenders


def test_the_rule_would_see_an_upward_import(tmp_path):
    bad = tmp_path / "m.py"
    bad.write_text("def f():\n    from experiments.evaluation.runner import compare\n")
    assert "experiments" in _imports(bad)


QUAD_ENV_LAYERS = (("jit", "layout", "io"), ("physics",), ("control",), ("episodes",),
                   ("envs",), ("runs",))
"""quad_env's own layers, bottom up: the foundation, the plant, the closed loop, the episode
draws, the envs, the evaluator. A sub-package imports only from the layers below it."""


def _quad_env_imports(path: Path) -> set[str]:
    """The quad_env sub-packages or top-level modules a module imports."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        modules = []
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            modules = [node.module]
        elif isinstance(node, ast.Import):
            modules = [a.name for a in node.names]
        names |= {m.split(".")[1] for m in modules
                  if m.startswith("quad_env.") and len(m.split(".")) > 1}
    return names


@pytest.mark.parametrize("layer", range(len(QUAD_ENV_LAYERS)))
def test_quad_env_sub_packages_import_only_downward(layer):
    above = {name for group in QUAD_ENV_LAYERS[layer + 1:] for name in group}
    offenders = {}
    for name in QUAD_ENV_LAYERS[layer]:
        target = ROOT / "quad_env" / name
        files = sorted(target.rglob("*.py")) if target.is_dir() else [target.with_suffix(".py")]
        for p in files:
            if _quad_env_imports(p) & above:
                offenders[str(p.relative_to(ROOT))] = sorted(_quad_env_imports(p) & above)
    assert not offenders, offenders


def test_every_quad_env_sub_package_has_a_layer():
    declared = {name for group in QUAD_ENV_LAYERS for name in group}
    present = {p.stem for p in (ROOT / "quad_env").iterdir()
               if (p.is_dir() and (p / "__init__.py").exists())
               or (p.suffix == ".py" and p.stem != "__init__")}
    assert present == declared, present ^ declared


def test_the_inner_rule_would_see_an_upward_import(tmp_path):
    bad = tmp_path / "m.py"
    bad.write_text("from quad_env.envs.task import TrackingTask\n")
    assert _quad_env_imports(bad) == {"envs"}


MAX_POSITIONAL = 10


def _wide_functions(path: Path) -> list[tuple[str, int]]:
    """Functions of a module that take more than MAX_POSITIONAL positional parameters."""
    return [(node.name, len(node.args.posonlyargs) + len(node.args.args))
            for node in ast.walk(ast.parse(path.read_text()))
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
            and len(node.args.posonlyargs) + len(node.args.args) > MAX_POSITIONAL]


def test_no_quad_env_function_takes_more_than_ten_positional_parameters():
    wide = {str(p.relative_to(ROOT)): _wide_functions(p)
            for p in sorted((ROOT / "quad_env").rglob("*.py")) if _wide_functions(p)}
    assert not wide, wide


def test_the_count_sees_a_wide_function_and_not_keyword_only_ones(tmp_path):
    module = tmp_path / "m.py"
    module.write_text("def wide(a, b, c, d, e, f, g, h, i, j, k):\n    pass\n"
                      "def narrow(self, a, *, b, c, d, e, f, g, h, i, j, k):\n    pass\n")
    assert _wide_functions(module) == [("wide", 11)]
