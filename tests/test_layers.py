"""The package's layers import one way only: agents -> benchmark -> runtimes -> task | dataset.

import-linter checks the contract in pyproject.toml on a copy of the source laid out as the
installed wheel is (agents/ becomes quad_envs.agents), so the test holds in an editable install
too. A planted import against the direction must make it fail.
"""

from __future__ import annotations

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
