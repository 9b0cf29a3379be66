"""The installed package works from any working directory and carries its data."""

import subprocess
import sys
from pathlib import Path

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
