"""The installed package works from any working directory and carries its data; the wheel holds
everything an installed QuadTrack needs (agents/ as quad_envs.agents, its pretrained policies, the
MJCFs, the trajectory data, the entry points of the CLIs and of the named policies), since no
source-checkout fallback exists for any of them."""

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

CODE = """
import gymnasium as gym, quad_envs
from quad_envs import trajectories
from quad_envs.task import model
env = gym.make("QuadTrack-v0", trajectory="circle")
obs, info = env.reset(seed=0)
assert obs.shape == (19,), obs.shape
assert len(trajectories.names()) >= 36
# every built-in vehicle ships beside the default one and loads
assert {model.model_path(v).parent for v in model.VEHICLES} == {model.model_path().parent}
for v in model.VEHICLES:
    model.VehicleParams.from_model(model.load_model(vehicle=v))
print(quad_envs.__file__)
print(model.model_path())
"""


def test_envs_work_from_another_directory(tmp_path):
    out = subprocess.run([sys.executable, "-c", CODE], cwd=tmp_path, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    pkg_file, model_file = (Path(line) for line in out.stdout.split())
    assert model_file.is_file() and model_file.name == "quadrotor.xml"
    installed = REPO not in pkg_file.resolve().parents
    if installed:  # a real install must find its data inside the installed package, not the checkout
        assert REPO not in model_file.resolve().parents
        assert pkg_file.parent in model_file.resolve().parents


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    build = tmp_path_factory.mktemp("build")
    leftovers = [p for p in (REPO / "build", REPO / "quadtrack.egg-info") if not p.exists()]
    try:  # setuptools builds in the source tree: what it leaves there that was not there before goes
        res = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
                              "-w", str(out), str(REPO)], capture_output=True, text=True, cwd=build)
    finally:
        for p in leftovers:
            shutil.rmtree(p, ignore_errors=True)
    if res.returncode != 0 and "No module named" in res.stderr:
        pytest.skip(f"cannot build a wheel here: {res.stderr.strip().splitlines()[-1]}")
    assert res.returncode == 0, res.stderr[-2000:]
    (path,) = out.glob("quadtrack-*.whl")
    return zipfile.ZipFile(path)


def test_the_wheel_maps_agents_and_data_into_the_package(wheel):
    names = set(wheel.namelist())
    for must in ("quad_envs/__init__.py", "quad_envs/agents/train.py", "quad_envs/agents/jax_learner.py",
                 "quad_envs/agents/pretrained/policy.npz", "quad_envs/agents/pretrained/run.json",
                 "quad_envs/agents/pretrained/timed.npz", "quad_envs/agents/pretrained/timed.run.json",
                 "quad_envs/assets/quadrotor.xml", "quad_envs/assets/racer.xml",
                 "quad_envs/trajectory_data/index.json", "quad_envs/trajectory_data/circle.csv"):
        assert must in names, must
    assert not any(n.startswith(("agents/", "tests/", "benchmarks/")) for n in names)


def test_the_wheel_declares_the_clis_and_the_named_policies(wheel):
    (ep_file,) = [n for n in wheel.namelist() if n.endswith(".dist-info/entry_points.txt")]
    text = wheel.read(ep_file).decode()
    for line in ("quadtrack-train = quad_envs.agents.train:main", "pretrained = quad_envs.agents.shipped:pretrained_policy",
                 "baseline = quad_envs.agents.baseline:named_policy",
                 "pretrained_timed = quad_envs.agents.shipped:pretrained_timed_policy"):
        assert line in text, line
