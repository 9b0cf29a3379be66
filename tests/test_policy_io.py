"""Weights-only policy files: round trip, and refusal of bad files with a named problem."""

import json
import numpy as np
import pytest

from quad_envs.benchmark.policy_file import MLPPolicy, PolicyFileError, load_policy


def tiny_policy(seed=0, norm=True):
    rng = np.random.default_rng(seed)
    sizes = [19, 8, 6, 4]
    ws = [rng.normal(0, 0.5, (o, i)) for i, o in zip(sizes[:-1], sizes[1:])]
    bs = [rng.normal(0, 0.1, o) for o in sizes[1:]]
    mean, var = (rng.normal(size=19), rng.uniform(0.5, 2, 19)) if norm else (None, None)
    return MLPPolicy(ws, bs, "elu", mean, var, meta={"env": {"action_mode": "ctbr"}})


def reference_forward(p, obs):
    x = np.clip((obs - p.obs_mean) / np.sqrt(p.obs_var + p.obs_epsilon), -p.obs_clip, p.obs_clip)
    for w, b in zip(p.weights[:-1], p.biases[:-1]):
        z = x @ w.T + b
        x = np.where(z > 0, z, np.exp(z) - 1)
    return np.clip(x @ p.weights[-1].T + p.biases[-1], -1, 1)


def test_round_trip_same_actions(tmp_path):
    p = tiny_policy()
    path = p.save(tmp_path / "sub" / "policy.npz")
    q = load_policy(path)
    obs = np.random.default_rng(1).normal(size=(32, 19))
    np.testing.assert_allclose(q(obs), reference_forward(p, obs), atol=1e-5)
    np.testing.assert_allclose(q(obs[0]), q(obs)[0], atol=1e-7)
    assert q.meta["env"]["action_mode"] == "ctbr" and q.meta["hidden"] == [8, 6]
    assert path.stat().st_size < 20_000
    assert not list(tmp_path.glob("sub/*.tmp*"))


def test_wrong_observation_size_is_refused():
    with pytest.raises(ValueError, match="size 19"):
        tiny_policy()(np.zeros(7))


def test_bad_files_are_refused_with_the_problem_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.npz"):
        load_policy(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file")
    with pytest.raises(PolicyFileError, match="junk.npz"):
        load_policy(junk)
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, meta=np.array([{"format": "x"}], dtype=object))
    with pytest.raises(PolicyFileError, match="weights-only"):
        load_policy(pickled)
    nometa = tmp_path / "nometa.npz"
    np.savez(nometa, w0=np.zeros((4, 19)))
    with pytest.raises(PolicyFileError, match="meta"):
        load_policy(nometa)
    good = tiny_policy().save(tmp_path / "good.npz")
    with np.load(good) as z:
        arrays = {k: z[k] for k in z.files}
    broken = dict(arrays)
    del broken["w1"]
    np.savez(tmp_path / "broken.npz", **broken)
    with pytest.raises(PolicyFileError, match="missing arrays"):
        load_policy(tmp_path / "broken.npz")
    bad_shape = dict(arrays, w1=np.zeros((6, 5), np.float32))
    np.savez(tmp_path / "shape.npz", **bad_shape)
    with pytest.raises(PolicyFileError, match="layer 1"):
        load_policy(tmp_path / "shape.npz")
    nan = dict(arrays, w0=np.full_like(arrays["w0"], np.nan))
    np.savez(tmp_path / "nan.npz", **nan)
    with pytest.raises(PolicyFileError, match="non-finite"):
        load_policy(tmp_path / "nan.npz")


def _with_meta(tmp_path, name, change):
    good = tiny_policy().save(tmp_path / "good.npz")
    with np.load(good) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(arrays["meta"].tobytes().decode())
    meta = change(meta)
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), np.uint8)
    path = tmp_path / name
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize("change, field", [
    (lambda m: [m], "'meta' must be a JSON object, got list"),
    (lambda m: dict(m, hidden=5), "meta.hidden must be a list of layer widths"),
    (lambda m: dict(m, obs_norm="yes"), "meta.obs_norm must be null or"),
    (lambda m: dict(m, env={"n_targets": [3]}), "meta.env.n_targets must be null or an integer >= 1, got [3]"),
    (lambda m: dict(m, activation="swish"), "meta.activation must be one of"),
])
def test_malformed_meta_names_the_field_and_the_cli_exits_2(tmp_path, capsys, change, field):
    path = _with_meta(tmp_path, "meta.npz", change)
    with pytest.raises(PolicyFileError) as info:
        load_policy(path)
    assert field in str(info.value) and "meta.npz" in str(info.value)
    from quad_envs.benchmark.cli import main

    assert main(["--policy", str(path), "--trajectories", "line_x", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and field in err


def test_zip_of_non_npy_members_is_refused(tmp_path):
    import zipfile

    path = tmp_path / "plain.npz"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("meta", "{}")
        z.writestr("w0.txt", "1 2 3")
    with pytest.raises(PolicyFileError, match=r"members \['meta', 'w0.txt'\] are not .npy arrays"):
        load_policy(path)


@pytest.mark.parametrize("change, message", [
    (lambda m: dict(m, obs_size=22), "meta.obs_size is 22 but the weights give 19"),
    (lambda m: dict(m, action_size=3), "meta.action_size is 3 but the weights give 4"),
    (lambda m: dict(m, hidden=[8]), "meta.hidden lists 1 hidden layer(s) but the file holds more weight matrices (w2)"),
    (lambda m: {k: v for k, v in m.items() if k != "hidden"}, "meta.hidden lists 0 hidden layer(s)"),
    (lambda m: dict(m, hidden=[8, 5]), "meta.hidden is [8, 5] but the weights give [8, 6]"),
])
def test_meta_that_disagrees_with_the_weights_is_refused(tmp_path, change, message):
    """Issue 23: meta.obs_size was not checked against the weights; a shorter meta.hidden
    silently dropped a layer (a different policy flew)."""
    path = _with_meta(tmp_path, "meta.npz", change)
    with pytest.raises(PolicyFileError) as info:
        load_policy(path)
    assert message in str(info.value) and "meta.npz" in str(info.value)
