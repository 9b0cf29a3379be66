"""The trajectory dataset: reference shapes, tags, files, loading/validation, complexity, plots."""

from __future__ import annotations

import dataclasses
import json
import math
import warnings

import numpy as np
import pytest

from quad_envs import trajectories as T
from quad_envs.dataset.records import _data_dir

# Point counts of the reference table (REFERENCE.md, "The trajectory dataset").
REFERENCE_COUNTS = {
    "line_x": 10, "line_xy": 50, "line_xyz": 50, "circle": 30, "ellipse": 50, "ouroboros": 35,
    "ouroboros_z": 50, "ouroboros_plus": 100, "ouroboros_plus_z": 80, "sin": 100, "spiral_v": 150,
    "spiral_h": 100, "swirl": 100, "tornado": 100, "wheel": 50, "line_fold": 10, "playground": 50,
    "retreat": 35, "roll": 53, "cross": 37,
}
TABLE_II = ["line_x", "line_xy", "line_xyz", "circle", "ellipse", "playground", "ouroboros", "ouroboros_z",
            "ouroboros_plus", "ouroboros_plus_z", "sin", "spiral_v", "tornado", "swirl"]


@pytest.fixture(scope="module")
def dataset() -> dict[str, T.Trajectory]:
    return T.generate()


def circle_points(n: int, radius: float = 1.0) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n)
    return np.stack([radius * (1 - np.cos(t)), radius * np.sin(t), np.ones(n)], axis=1)


# ------------------------------------------------------------------ base shapes


def test_base_shapes_have_the_reference_point_counts(dataset):
    assert set(REFERENCE_COUNTS) <= set(dataset)
    for name, n in REFERENCE_COUNTS.items():
        assert dataset[name].n_points == n, name
    assert list(T.BASE_NAMES) == list(REFERENCE_COUNTS)


@pytest.mark.parametrize("name, index, expected", [
    ("circle", 0, (0.0, 0.0, 1.0)),
    # t = 14/29 * 2 pi = 3.0333: (1 - cos t, sin t) = (1.99413, 0.10812); point 15 mirrors it in y
    ("circle", 14, (1.994, 0.108, 1.0)),
    ("circle", 15, (1.994, -0.108, 1.0)),
    ("circle", 29, (0.0, 0.0, 1.0)),
    ("line_x", 9, (0.0, 2.0, 1.0)),          # runs along y, as the reference data does
    ("line_x", 1, (0.0, 0.222, 1.0)),
    ("line_fold", 0, (0.0, 0.5, 1.0)),       # does not start at (0, 0, 1)
    ("line_fold", 1, (0.222, -0.5, 1.0)),
    ("ellipse", 0, (0.0, 0.0, 1.0)),
    ("sin", 99, (2.356, 0.0, 1.0)),          # t = 3 pi / 4, sin(6 pi) = 0
    ("spiral_v", 149, (0.0, 0.0, 2.5)),
    ("tornado", 99, (2.0, 0.0, 3.0)),        # r = 2, theta = 4 pi
    ("playground", 5, (1.0, 0.0, 1.0)),      # first point of the half circle (b)
    ("playground", 25, (0.99, 1.0, 1.0)),    # first point of the straight (c)
    ("playground", 49, (0.0, 0.0, 1.0)),
    ("retreat", 34, (-0.5, 0.0, 2.0)),
    ("roll", 3, (0.4, 0.0, 1.0)),
    ("roll", 52, (1.5, 0.0, 1.0)),
    ("cross", 0, (0.0, 0.0, 1.5)),           # the reference's cross raised by 0.5 m (CROSS_LIFT_M)
    ("cross", 36, (0.5, 0.0, 1.0)),          # the reference's descends to z = 0.5, below the floor
])
def test_base_shape_coordinates_by_hand(dataset, name, index, expected):
    np.testing.assert_array_equal(dataset[name].points[index], expected)


def test_all_coordinates_are_rounded_to_millimetres(dataset):
    for traj in dataset.values():
        milli = traj.points * 1000
        np.testing.assert_allclose(milli, np.round(milli), atol=1e-6, err_msg=traj.name)
        assert not np.any(np.signbit(traj.points) & (traj.points == 0)), f"{traj.name} has -0.0"


# ------------------------------------------------------------------ the set and its tags


def test_dataset_size_and_tags(dataset):
    assert len(dataset) >= 36
    families = set(T.BASE_NAMES) | {"composite"}
    for name, traj in dataset.items():
        assert traj.name == name
        cls, family, split = traj.tags
        assert cls == ("common" if name in TABLE_II else "uncommon"), name
        assert family in families and traj.family == family
        assert split in ("train", "held_out") and traj.split == split
        if name in T.BASE_NAMES:
            assert family == name
    assert [n for n in dataset if dataset[n].tags[0] == "common"] == [n for n in dataset if n in TABLE_II]
    assert len([n for n in dataset if "common" in dataset[n].tags]) == 14


def test_held_out_split_measures_generalisation(dataset):
    held = [t for t in dataset.values() if t.split == "held_out"]
    assert 0.25 <= len(held) / len(dataset) <= 0.30
    assert all(dataset[n].split == "train" for n in TABLE_II)
    # some uncommon shapes are held out as whole families: never seen in training
    unseen = {t.family for t in held} - {t.family for t in dataset.values() if t.split == "train"}
    assert len(unseen & set(T.BASE_NAMES)) >= 3
    # and some held-out trajectories are variants of trained families
    assert any(t.name not in T.BASE_NAMES and t.family not in unseen for t in held)


def test_variants_obey_the_flight_rules(dataset):
    variants = [t for t in dataset.values() if t.name not in T.BASE_NAMES]
    assert len(variants) >= 16
    for traj in variants:
        p = traj.points
        assert p[:, 2].min() >= 1.0, traj.name
        steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
        assert steps.max() <= 0.5 and steps.min() > 0, traj.name
        np.testing.assert_array_equal(p[0], (0.0, 0.0, 1.0), err_msg=traj.name)


def test_every_dataset_trajectory_is_flyable_and_the_held_out_split_is_whole():
    from quad_envs.task.config import TaskConfig
    from quad_envs.task.tracking import unflyable_reason

    task = TaskConfig()
    refused = {n: unflyable_reason(T.load(n).points, task) for n in T.names()}
    assert {n: r for n, r in refused.items() if r is not None} == {}
    held = T.names("held_out")
    assert len(held) == 11 and "cross" in held and "cross_lifted" not in T.names()
    # the reference's cross (z down to 0.5 m) would be refused: the lift is what makes it flyable
    reference_cross = T.load("cross").points - np.array([0.0, 0.0, 0.5])
    assert "below the 0.8 m floor" in unflyable_reason(reference_cross, task)


def test_default_env_vector_env_and_both_checkers_raise_no_warning():
    """gym.make("QuadTrack-v0") with its default pool (every trajectory), make_vec and both env
    checkers, with every warning an error (the render check needs a display: skipped)."""
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import quad_envs  # noqa: F401  (registers the env)

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make("QuadTrack-v0")
        assert env.unwrapped.skipped_trajectories == {}
        check_env(env.unwrapped, skip_render_check=True)
        env.close()
        vec = gym.make_vec("QuadTrack-v0", num_envs=2, vectorization_mode="vector_entry_point")
        vec.reset(seed=0)
        vec.step(vec.action_space.sample())
        vec.close()
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make("QuadTrack-v0")
        sb3_checker.check_env(env.unwrapped, warn=True)
        env.close()


def test_names_filters_by_tag(dataset):
    assert T.names() == list(dataset) == T.names("all") == T.names(None)
    assert set(T.names("common")) == set(TABLE_II)
    assert T.names("uncommon") == [n for n in dataset if n not in TABLE_II]
    assert T.names("train") == [n for n, t in dataset.items() if t.split == "train"]
    assert T.names("held_out") == [n for n, t in dataset.items() if t.split == "held_out"]
    circles = T.names("circle")
    assert circles[0] == "circle" and "circle_small" in circles and "ellipse" not in circles
    assert all(dataset[n].family == "circle" for n in circles)
    with pytest.raises(ValueError, match="held_out"):
        T.names("helt_out")


# ------------------------------------------------------------------ files


def data_files() -> dict[str, bytes]:
    """The committed (or installed) dataset files, read through the package's own lookup."""
    return {f.name: f.read_bytes() for f in _data_dir().iterdir() if f.name.endswith((".csv", ".json"))}


def test_committed_files_match_generate(dataset):
    files = data_files()
    assert sorted(files) == sorted([f"{n}.csv" for n in dataset] + ["index.json"])
    for name, traj in dataset.items():
        assert files[f"{name}.csv"].decode("utf-8") == T.format_csv(traj.points), name
    committed = json.loads(files["index.json"])
    assert committed == json.loads(T.format_index(T.build_index(dataset)))


def test_index_content(dataset):
    index = json.loads(_data_dir().joinpath("index.json").read_text(encoding="utf-8"))
    by_name = {e["name"]: e for e in index}
    assert list(by_name) == list(dataset)
    for e in index:
        traj = dataset[e["name"]]
        assert e["tags"] == list(traj.tags) and e["n_points"] == traj.n_points
        assert e["length_m"] == pytest.approx(traj.length, abs=1e-4)
        assert set(e["complexity"]) == set(T.COMPLEXITY_METHODS)
        assert e["complexity"]["reference"] == pytest.approx(T.complexity(traj.points), abs=1e-6)
        level = e["complexity_level_common"]
        assert (level is None) == ("uncommon" in traj.tags)
    levels = [by_name[n]["complexity_level_common"] for n in TABLE_II]
    assert min(levels) == 1 and max(levels) == 10
    assert by_name["line_x"]["complexity_level_common"] == 1


def test_regenerate_cli_writes_the_committed_files(tmp_path):
    assert T.main(["regenerate", "--out", str(tmp_path)]) == 0
    committed = data_files()
    written = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert sorted(written) == sorted(committed)
    for name, data in written.items():
        assert data == committed[name], name


def test_load_by_name(dataset):
    traj = T.load("circle")
    assert traj == dataset["circle"]
    assert traj.tags == ("common", "circle", "train") and traj.split == "train" and traj.family == "circle"
    assert traj.points.dtype == np.float64 and traj.points.shape == (30, 3)
    assert not traj.points.flags.writeable
    with pytest.raises(ValueError):
        traj.points[0, 0] = 5.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        traj.name = "other"
    assert traj.length == pytest.approx(6.27, abs=0.01)
    assert T.load("circle") is traj  # cached
    with pytest.raises(ValueError, match="circle"):
        T.load("circel")


# ------------------------------------------------------------------ user CSVs


def test_user_csv_loads_by_str_and_path(tmp_path):
    file = tmp_path / "my_path.csv"
    file.write_text(" x , y , z \n0,0,1\n0.5,0,1.2\n\n1.0,0.25,1.5\n", encoding="utf-8")
    for arg in (file, str(file)):
        traj = T.load(arg)
        assert traj.name == "my_path" and traj.tags == ("user",)
        assert traj.family == "user" and traj.split == "held_out"
        np.testing.assert_array_equal(traj.points, [[0, 0, 1], [0.5, 0, 1.2], [1.0, 0.25, 1.5]])
        assert not traj.points.flags.writeable


def test_missing_file_names_the_path(tmp_path):
    missing = tmp_path / "nope.csv"
    with pytest.raises(FileNotFoundError, match="nope.csv"):
        T.load(missing)
    with pytest.raises(FileNotFoundError, match="nope.csv"):
        T.load(str(missing))


@pytest.mark.parametrize("content, line, word", [
    ("", 1, "empty"),
    ("\n  \n", 1, "empty"),
    ("0,0,1\n1,0,1\n", 1, "missing header"),
    ("x,y\n0,0\n1,0\n", 1, "header"),
    ("a,b,c\n0,0,1\n1,0,1\n", 1, "header"),
    ("x,y,z\n0,0,1\n1,0\n", 3, "columns"),
    ("x,y,z\n0,0,1\n1,0,1,4\n", 3, "columns"),
    ("x,y,z\n0,0,1\n1,abc,1\n", 3, "non-numeric"),
    ("x,y,z\n0,0,1\n1,,1\n", 3, "non-numeric"),
    ("x,y,z\n0,0,1\nnan,0,1\n", 3, "non-finite"),
    ("x,y,z\n0,0,1\n1,0,inf\n", 3, "non-finite"),
    ("x,y,z\n", 1, "distinct"),
    ("x,y,z\n0,0,1\n", 2, "distinct"),
    ("x,y,z\n0,0,1\n1,0,1\n1,0,1\n", 4, "duplicate"),
    ("x,y,z\n0,0,1\n150,0,1\n", 3, "bounds"),
    ("x,y,z\n0,0,1\n0,-100.5,1\n", 3, "bounds"),
    ("x,y,z\n0,0,1\n0,0,-0.1\n", 3, "bounds"),
    ("x,y,z\n0,0,1\n\n1,0,1\n2,zz,1\n", 5, "non-numeric"),  # blank lines still count
    ("x,y,z\n0,0,1\n1_0,0,1\n", 3, "plain decimal"),  # float() reads 1_0 as 10
    ("x,y,z\n0,0,1\n1,0,\u0661\n", 3, "plain decimal"),  # an Arabic-Indic digit one
])
def test_malformed_csv_is_refused_with_file_line_and_problem(tmp_path, content, line, word):
    file = tmp_path / "bad_file.csv"
    file.write_text(content, encoding="utf-8")
    with pytest.raises(ValueError) as info:
        T.load(file)
    message = str(info.value)
    assert "bad_file.csv" in message
    assert f"line {line}:" in message
    assert word in message


def test_plain_decimals_still_load(tmp_path):
    file = tmp_path / "ok.csv"
    file.write_text("x,y,z\n0,0,1\n+1.5e-1,.5,1.\n-2E1,0,1\n", encoding="utf-8")
    np.testing.assert_array_equal(T.load(file).points, [[0, 0, 1], [0.15, 0.5, 1.0], [-20, 0, 1]])


def test_non_utf8_csv_names_the_file_line_and_byte(tmp_path):
    file = tmp_path / "latin.csv"
    file.write_bytes("x,y,z\n0,0,1\n# caf\u00e9\n".encode("latin-1"))
    with pytest.raises(ValueError, match=r"latin\.csv: line 3: not UTF-8 text \(byte 0xe9 at offset 17\)"):
        T.load(file)


def test_bounds_are_documented_constant():
    assert T.COORDINATE_BOUNDS == ((-100.0, 100.0), (-100.0, 100.0), (0.0, 100.0))


# ------------------------------------------------------------------ complexity


def test_reference_complexity_of_a_square_by_hand():
    square = np.array([[0, 0, 1], [2, 0, 1], [2, 2, 1], [0, 2, 1], [0, 0, 1]], float)
    # three 90 degree turns over 8 m of path
    assert T.complexity(square) == pytest.approx(270 / math.log(8), rel=1e-12)
    assert T.complexity(square, "reference") == pytest.approx(129.8425537, rel=1e-9)
    # a sampled circle of radius 1: 28 turns of 360/29 deg over 29 chords of 2 sin(pi/29)
    chord = 2 * math.sin(math.pi / 29)
    assert T.complexity(circle_points(30)) == pytest.approx(28 * 360 / 29 / math.log(29 * chord), rel=1e-9)


def test_straight_lines_score_zero_by_every_method(dataset):
    lines = [dataset[n].points for n in ("line_x", "line_xy", "line_xyz", "line_xyz_steep")]
    lines.append(np.linspace([0, 0, 1], [3.7, -2.1, 5.3], 17))
    for pts in lines:
        for method in T.COMPLEXITY_METHODS:
            assert T.complexity(pts, method) == 0.0, method


def test_reference_length_of_one_metre_is_infinite_not_a_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert T.complexity(np.array([[0, 0, 1], [0.5, 0, 1], [0.5, 0.5, 1]])) == math.inf


def test_complexity_levels():
    np.testing.assert_array_equal(T.complexity_levels([0.0, 1.0, 10.0]), [1, 2, 10])
    np.testing.assert_array_equal(T.complexity_levels([5.0, 3.0, 4.0]), [10, 1, 6])  # 5.5 rounds to even
    np.testing.assert_array_equal(T.complexity_levels([2.0, 2.0]), [1, 1])
    assert T.complexity_levels({"a": 1.0, "b": 2.0}).tolist() == [1, 10]
    levels = T.complexity_levels([T.complexity(T.load(n)) for n in TABLE_II])
    assert levels.dtype.kind == "i" and levels.min() == 1 and levels.max() == 10
    with pytest.raises(ValueError):
        T.complexity_levels([1.0, math.inf])


def test_report_equation_edge_cases():
    one_deg = math.radians(1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # never a numpy warning
        line = np.linspace([0, 0, 1], [1, 1, 1], 5)
        assert T.complexity(line, "report") == 0.0  # sum alpha = 0: L / ln(0) -> 0
        assert not math.copysign(1.0, T.complexity(line, "report")) < 0  # +0.0, not -0.0
        bend = np.array([[0, 0, 1], [1, 0, 1], [1 + math.cos(one_deg), math.sin(one_deg), 1]])
        assert T.complexity(bend, "report") == math.inf  # sum alpha = 1 deg: ln(1) = 0
        half = math.radians(0.5)
        small = np.array([[0, 0, 1], [1, 0, 1], [1 + math.cos(half), math.sin(half), 1]])
        assert T.complexity(small, "report") == pytest.approx(2 / math.log(0.5))  # negative
    square = np.array([[0, 0, 1], [2, 0, 1], [2, 2, 1], [0, 2, 1], [0, 0, 1]], float)
    assert T.complexity(square, "report") == pytest.approx(8 / math.log(270))


def test_curvature_is_invariant_to_resampling():
    coarse = T.complexity(circle_points(30), "curvature")
    dense = T.complexity(circle_points(300), "curvature")
    assert coarse > 0.5
    assert abs(coarse - dense) / dense < 0.02
    # also on the rounded dataset files: circle (30 points) vs circle_dense (300 points)
    a, b = T.complexity(T.load("circle"), "curvature"), T.complexity(T.load("circle_dense"), "curvature")
    assert abs(a - b) / b < 0.02
    # and a polyline subdivided into 5x more points on the same segments scores the same
    sq = np.array([[0, 0, 1], [2, 0, 1], [2, 2, 1], [0, 2, 1], [0, 0, 1]], float)
    u = np.linspace(0, 1, 6)[:-1, None]
    fine = np.concatenate([sq[i] + u * (sq[i + 1] - sq[i]) for i in range(4)] + [sq[-1:]])
    assert T.complexity(fine, "curvature") == pytest.approx(T.complexity(sq, "curvature"), rel=0.02)


def test_curvature_grows_for_smaller_loops_and_matches_its_formula():
    big = T.complexity(circle_points(30, 1.0), "curvature")
    small = T.complexity(circle_points(30, 0.5), "curvature")
    assert small >= big
    # a circle of radius R: sqrt(V^2 / (A R)) - 1
    kappa_c = T.CURVATURE_A_LAT / T.CURVATURE_V_MAX**2
    assert T.complexity(circle_points(300, 1.0), "curvature") == pytest.approx(math.sqrt(1 / kappa_c) - 1, rel=0.01)
    # a circle bigger than the turn radius at top speed costs nothing
    assert T.complexity(circle_points(300, 5.0), "curvature") == 0.0


def test_curvature_ranks_shapes_sensibly(dataset):
    score = {n: T.complexity(t, "curvature") for n, t in dataset.items()}
    assert score["line_x"] == score["line_xy"] == 0.0
    for hard in ("sin", "line_fold", "circle_small", "spiral_v_tight", "swirl_small"):
        assert score[hard] > 1.3 * score["circle"], hard
    assert score["circle_large"] < score["circle"] < score["circle_small"]
    # geometry, not orientation
    assert score["ellipse_rot45"] == pytest.approx(score["ellipse"], rel=0.01)
    assert score["wheel"] == pytest.approx(score["circle"], rel=0.01)


def test_complexity_rejects_unknown_methods_and_bad_shapes():
    with pytest.raises(ValueError, match="curvature"):
        T.complexity(circle_points(10), "bogus")
    with pytest.raises(ValueError):
        T.complexity(np.zeros((4, 2)))
    assert set(T.COMPLEXITY_METHODS) >= {"reference", "report", "curvature"}
    assert T.COMPLEXITY_METHODS[:2] == ("reference", "report")


# ------------------------------------------------------------------ command line and pictures


def test_plots_command_writes_pngs(tmp_path):
    out = tmp_path / "pics"
    assert T.main(["plots", "--out", str(out), "--names", "circle", "line_fold", "--dpi", "40"]) == 0
    for name in ("gallery.png", "complexity_common.png"):
        data = (out / name).read_bytes()
        assert len(data) > 1000 and data[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("argv", [[], ["frobnicate"], ["plots"], ["plots", "--out", "x", "--names", "nope"],
                                  ["regenerate", "--bogus"]])
def test_bad_cli_arguments_exit_nonzero(argv):
    with pytest.raises(SystemExit) as info:
        T.main(argv)
    assert info.value.code != 0


def test_curvature_profile_of_the_unit_circle_is_one_per_metre_and_the_feasibility_script_uses_it(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    s, kappa = T.curvature_profile(T.load("circle").points)
    inner = (s > 0.5) & (s < s[-1] - 0.5)  # away from the ends, where the smoothing window is cut
    np.testing.assert_allclose(kappa[inner], 1.0, rtol=0.1)  # 30 waypoints: the corners ripple it by ~5 %
    out = tmp_path / "feasibility.json"
    script = Path(__file__).resolve().parent.parent / "benchmarks" / "timed_feasibility.py"
    subprocess.run([sys.executable, str(script), "--trajectories", "line_x,circle,sin", "--speeds", "2,4",
                    "--json", str(out)], check=True, capture_output=True)
    report = json.loads(out.read_text())
    assert 15.0 < report["max_sideways_accel"] < 25.0  # thrust to weight ~2.2
    rows = {r["name"]: r for r in report["rows"]}
    assert rows["line_x"]["4"]["max_accel"] == 0.0
    assert rows["circle"]["2"]["max_accel"] == pytest.approx(4.0, rel=0.1)  # v^2 / r, r = 1 m
    assert rows["circle"]["4"]["share_over_limit"] == 0.0
    assert rows["sin"]["2"]["share_over_limit"] > 0.05  # sin 8t's turns need more than the rotors give at 2 m/s


# ------------------------------------------------------------------ regenerate: only its own folder
def _foreign_folder(tmp_path):
    """Issue 23's reproduction: a user's folder whose index.json names a CSV of theirs, one
    outside the folder and one by absolute path."""
    outside = tmp_path / "outside"
    outside.mkdir()
    victim, absolute = outside / "victim.csv", tmp_path / "absolute.csv"
    for f in (victim, absolute):
        f.write_text("x,y,z\n0,0,1\n1,0,1\n")
    data = tmp_path / "mydata"
    data.mkdir()
    (data / "flight1.csv").write_text("x,y,z\n0,0,1\n2,0,1\n")
    (data / "circle.csv").write_text("x,y,z\n0,0,1\n3,0,1\n")  # a same-named CSV of the user's
    index = json.dumps([{"name": "flight1"}, {"name": "../outside/victim"}, {"name": str(absolute)[:-4]}])
    (data / "index.json").write_text(index)
    return data, [victim, absolute, data / "flight1.csv", data / "circle.csv", data / "index.json"]


def test_regenerate_refuses_a_folder_it_did_not_write_and_touches_nothing(tmp_path, capsys):
    data, files = _foreign_folder(tmp_path)
    before = {f: f.read_bytes() for f in files}
    assert T.main(["regenerate", "--out", str(data)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not written by quadtrack-dataset" in err, err
    assert {f: f.read_bytes() for f in files} == before  # nothing deleted, nothing overwritten
    assert sorted(p.name for p in data.iterdir()) == ["circle.csv", "flight1.csv", "index.json"]


def test_regenerate_never_leaves_the_folder_even_for_an_index_in_its_own_format(tmp_path, capsys):
    """An index laid out exactly as format_index writes it, listing names with separators, an
    absolute path or '..': refused before anything is touched."""
    outside = tmp_path / "victim.csv"
    outside.write_text("x,y,z\n0,0,1\n1,0,1\n")
    entry = {k: None for k in ("name", "tags", "n_points", "length_m", "complexity", "complexity_level_common")}
    for bad in ("../victim", str(tmp_path / "victim"), "a/b", ".."):
        data = tmp_path / "ours"
        data.mkdir(exist_ok=True)
        (data / "index.json").write_text(T.format_index([dict(entry, name=bad)]))
        assert T.main(["regenerate", "--out", str(data)]) == 2
        assert "not a plain file name" in capsys.readouterr().err
        assert outside.is_file()
        assert sorted(p.name for p in data.iterdir()) == ["index.json"]


def test_regenerate_refuses_a_link_out_of_the_folder_and_a_non_empty_folder(tmp_path, capsys):
    victim = tmp_path / "victim.csv"
    victim.write_text("x,y,z\n0,0,1\n1,0,1\n")
    data = tmp_path / "data"
    assert T.main(["regenerate", "--out", str(data)]) == 0  # a new folder
    (data / "circle.csv").unlink()
    (data / "circle.csv").symlink_to(victim)
    assert T.main(["regenerate", "--out", str(data)]) == 2
    assert "outside" in capsys.readouterr().err and victim.read_text() == "x,y,z\n0,0,1\n1,0,1\n"
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    assert T.main(["regenerate", "--out", str(other)]) == 2
    assert "not empty" in capsys.readouterr().err and sorted(p.name for p in other.iterdir()) == ["notes.txt"]


def test_regenerate_rewrites_its_own_folder_and_removes_only_its_stale_csvs(tmp_path, dataset):
    data = tmp_path / "data"
    small = {n: dataset[n] for n in ("line_x", "circle")}
    T.write_dataset(data, small)
    (data / "notes.txt").write_text("the user's")  # not listed by the index: left alone
    T.write_dataset(data, {"circle": dataset["circle"]})
    assert sorted(p.name for p in data.iterdir()) == ["circle.csv", "index.json", "notes.txt"]
    assert T.main(["regenerate", "--out", str(data)]) == 0
    assert len(list(data.glob("*.csv"))) == len(dataset) and (data / "notes.txt").is_file()


def test_plots_out_an_existing_file_is_one_line_exit_2(tmp_path, capsys):
    target = tmp_path / "taken.png"
    target.write_bytes(b"mine")
    with pytest.raises(SystemExit) as info:
        T.main(["plots", "--out", str(target)])
    err = capsys.readouterr().err.strip()
    assert info.value.code == 2 and len(err.splitlines()) == 1 and "is a file" in err
    assert target.read_bytes() == b"mine"


@pytest.mark.parametrize("spec", ["train+", "+train", "train++procedural", "+", "train+ +circle"])
def test_a_plus_mix_with_an_empty_part_is_refused(spec):
    """Issue 23: "train+" was accepted as "train". Every part of a mix must name something."""
    with pytest.raises(ValueError, match="empty entry in the trajectory mix"):
        T.resolve_trajectories(spec)


def test_names_and_tags_win_over_files_and_folders_of_the_same_name(tmp_path, monkeypatch):
    """Issue 23 #5: a folder common/ or train/ in the working directory broke the default
    selection; a file named held_out replaced the tag. A path must look like one."""
    monkeypatch.chdir(tmp_path)
    for folder in ("common", "train", "circle"):
        (tmp_path / folder).mkdir()
    (tmp_path / "held_out").write_text("x,y,z\n0,0,1\n1,0,1\n")
    (tmp_path / "line_x").write_text("x,y,z\n0,0,1\n5,0,1\n")
    assert T.resolve_trajectories("common") == T.names("common")
    assert T.resolve_trajectories("train") == T.names("train")
    assert T.resolve_trajectories("held_out") == T.names("held_out")
    assert T.resolve_trajectories("held_out+circle") == T.names("held_out") + ["circle"]
    assert T.load("line_x").tags != ("user",) and T.load("circle").n_points > 2
    user = T.load("./held_out")  # a separator makes it a path
    assert user.tags == ("user",) and user.n_points == 2
    assert T.resolve_trajectories("./held_out") == ["./held_out"]
    with pytest.raises(ValueError, match="must end in .csv or hold a separator"):
        T.load("mystery")  # neither a name nor path-like: never read from the working directory


def test_a_huge_csv_is_refused_before_it_is_read_or_parsed(tmp_path):
    """Issue 23: a 100 MB CSV took 3 min and 4 GB. Files beyond MAX_CSV_BYTES are refused from
    their size (a sparse file: nothing is read), beyond MAX_WAYPOINTS rows before parsing."""
    import time

    big = tmp_path / "big.csv"
    with open(big, "wb") as f:
        f.write(b"x,y,z\n0,0,1\n1,0,1\n")
        f.truncate(100_000_000)
    start = time.perf_counter()
    with pytest.raises(ValueError, match=r"big.csv: 100,000,000 bytes is more than a trajectory CSV may hold"):
        T.load(str(big))
    assert time.perf_counter() - start < 1.0
    rows = "\n".join(f"{i % 400 * 0.1:.1f},{i // 400 * 0.1:.1f},1" for i in range(T.MAX_WAYPOINTS + 1))
    many = tmp_path / "many.csv"
    many.write_text("x,y,z\n" + rows + "\n")
    assert many.stat().st_size < T.MAX_CSV_BYTES
    with pytest.raises(ValueError, match=rf"many.csv: line {T.MAX_WAYPOINTS + 2}: too many waypoints"):
        T.load(str(many))
    ok = tmp_path / "ok.csv"
    ok.write_text("x,y,z\n" + "\n".join(rows.splitlines()[: T.MAX_WAYPOINTS]) + "\n")
    assert T.load(str(ok)).n_points == T.MAX_WAYPOINTS
