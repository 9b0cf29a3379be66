"""The package's layers import one way only: agents -> benchmark -> runtimes -> task | dataset.

import-linter checks the contract in pyproject.toml on a copy of the source laid out as the
installed wheel is (agents/ becomes quad_envs.agents), so the test holds in an editable install
too. A planted import against the direction must make it fail.
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _wheel_layout(tmp_path: Path) -> Path:
    root = tmp_path / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "pretrained")
    shutil.copytree(REPO / "quad_envs", root / "quad_envs", ignore=ignore)
    shutil.copytree(REPO / "agents", root / "quad_envs" / "agents", ignore=ignore)
    return root


def _lint(root: Path) -> subprocess.CompletedProcess:
    lint = shutil.which("lint-imports") or str(Path(sys.executable).parent / "lint-imports")
    if not Path(lint).exists():
        pytest.skip("import-linter is not installed (dev extra)")
    env = dict(os.environ, PYTHONPATH=str(root))
    return subprocess.run([lint, "--config", str(REPO / "pyproject.toml"), "--no-cache"], cwd=root,
                          env=env, capture_output=True, text=True, timeout=120)


def test_layers_import_one_way(tmp_path):
    res = _lint(_wheel_layout(tmp_path))
    assert res.returncode == 0, res.stdout + res.stderr
    assert "1 kept, 0 broken" in res.stdout


def test_an_import_against_the_layers_is_caught(tmp_path):
    root = _wheel_layout(tmp_path)
    (root / "quad_envs" / "task" / "_planted.py").write_text("import quad_envs.runtimes.cpu_env\n")
    res = _lint(root)
    assert res.returncode != 0
    assert "quad_envs.task._planted -> quad_envs.runtimes.cpu_env" in res.stdout


# ------------------------------------------------------------------ no import cycles, no private names
# The layers contract reads imports at any nesting, but it allows a cycle inside one layer, and an
# import placed inside a function hides a cycle from the reader. These checks read every module
# with ast, counting imports at any nesting level (inside functions too).

def _modules(repo: Path = REPO) -> dict[str, Path]:
    """{dotted name: file} of quad_envs/ and of agents/, named as installed (quad_envs.agents)."""
    mods = {}
    for folder, package in ((repo / "quad_envs", "quad_envs"), (repo / "agents", "quad_envs.agents")):
        for file in folder.rglob("*.py"):
            if "pretrained" in file.parts:
                continue
            parts = [package, *file.relative_to(folder).with_suffix("").parts]
            mods[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = file
    return mods


def _imports(name: str, file: Path, mods: dict[str, Path]):
    """(line, imported module, imported name or None) of every quad_envs import of a module."""
    for node in ast.walk(ast.parse(file.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            yield from ((node.lineno, a.name, None) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                package = name.split(".") if file.name == "__init__.py" else name.split(".")[:-1]
                base = ".".join(package[:len(package) - node.level + 1] + ([base] if base else []))
            for a in node.names:
                sub = f"{base}.{a.name}"
                yield (node.lineno, sub, None) if sub in mods else (node.lineno, base, a.name)


def _import_graph(mods: dict[str, Path]) -> dict[str, set[str]]:
    graph = {}
    for name, file in mods.items():
        targets = set()
        for _, target, _ in _imports(name, file, mods):
            while target and target not in mods:  # quad_envs.x.y.Name -> the module that defines it
                target = target.rpartition(".")[0]
            if target and target != name:
                targets.add(target)
        graph[name] = targets
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while not component or component[-1] != v:
                component.append(stack.pop())
                on_stack.discard(component[-1])
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def _private_imports(mods: dict[str, Path]) -> list[str]:
    """``module:line imports other.module._name`` for every private name (not a private module
    such as quad_envs._files, which is the package's own) imported from another quad_envs module."""
    return [f"{name}:{line} imports {source}.{imported}"
            for name, file in mods.items() if not name.startswith("quad_envs.agents")
            for line, source, imported in _imports(name, file, mods)
            if imported and imported.startswith("_") and not imported.startswith("__")
            and source.startswith("quad_envs")]


def test_no_import_cycles_counting_imports_inside_functions():
    cycles = _cycles(_import_graph(_modules()))
    assert cycles == [], f"modules importing each other (at any nesting level): {cycles}"


def test_no_private_names_imported_across_modules():
    assert _private_imports(_modules()) == []


def test_a_cycle_or_a_private_import_hidden_in_a_function_is_caught(tmp_path):
    for folder in ("quad_envs", "agents"):
        shutil.copytree(REPO / folder, tmp_path / folder, ignore=shutil.ignore_patterns("__pycache__", "pretrained"))
    task = tmp_path / "quad_envs" / "task"
    (task / "planted_a.py").write_text("from quad_envs.task import planted_b\n")
    (task / "planted_b.py").write_text("def f():\n    from quad_envs.task.planted_a import _hidden\n")
    mods = _modules(tmp_path)
    assert ["quad_envs.task.planted_a", "quad_envs.task.planted_b"] in _cycles(_import_graph(mods))
    assert _private_imports(mods) == ["quad_envs.task.planted_b:2 imports quad_envs.task.planted_a._hidden"]
