"""The benchmark version, the provenance every result JSON records, comparison tables that
refuse mixed versions, and the committed leaderboard staying in step with its entries."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import quad_envs
from quad_envs import bench
from quad_envs.benchmark import leaderboard, provenance
from quad_envs.trajectories import names

ROOT = Path(__file__).resolve().parents[1]
ENTRIES = ROOT / "benchmarks" / "results" / "leaderboard"

# What v0 stands for. A change to the default env config, the MJCF, the dataset or the
# procedural test set changes these digests: then bump quad_envs.task.version.BENCHMARK_VERSION (README, "Benchmark
# version") and pin the new digests here under the new version.
PINNED = {
    "v0": {
        # Re-pinned on 2026-12-15 for training-only fields whose defaults change nothing (random_start 0,
        # random_start_speed, stall_steps 0; shaped terms path_progress and yaw at weight 0): the
        # baseline's common-14 results re-measured identical (every mean error and step count).
        "env_config_sha256": "220b248d72f52064f2687ea4c168a63838c342dcc561feeb7fb834933c99cdd4",
        "model_sha256": "41c3127a7bb5074f76a683be07fb39f46fac4232d9d34fb8d46681dc44e92452",
        # Re-pinned at the v0 freeze (issue 28): cross raised by 0.5 m (every trajectory flyable),
        # cross_lifted dropped (it was the same path); docs/benchmark.md, "Changelog".
        "dataset_sha256": "71359cc689a5e0dacdb63f11d34df5358e37a9e0c0d645d55b8e2721881f2f51",
        # The procedural test set (procedural:100), pinned at the freeze: a change to the procedural
        # generator or to the set's seed stream changes it.
        "procedural_set_sha256": "3f5635937dec79d48c5af29d57c6ad8930b5c6b08f074722dfb388531e00fb3e",
    },
}


def hover(obs):
    return np.array([0.0, 0.0, 0.0, 2 * 0.028 * 9.81 / 0.6 - 1], dtype=np.float32)


@pytest.fixture(scope="module")
def result_json(tmp_path_factory):
    results = bench.evaluate(hover, ["line_x"], episodes=2, seed=5, env_kwargs={"max_steps": 30})
    path = tmp_path_factory.mktemp("res") / "hover.json"
    bench.write_json(results, path, meta={"policy": "hover"})
    return path


def test_fingerprint_is_pinned_to_the_benchmark_version():
    assert quad_envs.ENV_ID == f"QuadTrack-{quad_envs.BENCHMARK_VERSION}"
    assert quad_envs.BENCHMARK_VERSION in PINNED, "new benchmark version: pin its fingerprint in PINNED"
    assert provenance.task_fingerprint() == PINNED[quad_envs.BENCHMARK_VERSION], (
        "the task's defaults, vehicle or dataset changed: bump BENCHMARK_VERSION and re-pin")


def test_fingerprint_sees_a_default_change(monkeypatch):
    from quad_envs.task import config

    before = provenance.task_fingerprint()["env_config_sha256"]
    default = config.EnvConfig
    monkeypatch.setattr(config, "EnvConfig", lambda: default(timing=config.Timing(max_steps=1601)))
    assert provenance.task_fingerprint()["env_config_sha256"] != before



def test_fingerprint_sees_a_default_change_of_a_later_field(monkeypatch):
    """Fields added after v0 (domain randomisation, timed reference) are left out only at their
    neutral defaults: switching one on by default changes the fingerprint."""
    from quad_envs.task import config

    before = provenance.task_fingerprint()["env_config_sha256"]
    default = config.EnvConfig
    monkeypatch.setattr(config, "EnvConfig", lambda: default(domain_randomization="train"))
    assert provenance.task_fingerprint()["env_config_sha256"] != before

def test_result_json_records_version_digests_options_and_seeds(result_json):
    meta = json.loads(result_json.read_text())["meta"]
    assert meta["benchmark_version"] == quad_envs.BENCHMARK_VERSION == "v0"
    assert meta["quadtrack_version"] == quad_envs.__version__
    assert meta["env_id"] == "QuadTrack-v0"
    files = meta["trajectory_set"]["files"]
    assert [f["name"] for f in files] == ["line_x"]
    from quad_envs._files import sha256_file
    from quad_envs.dataset import dataset_files

    assert files[0]["sha256"] == sha256_file(dataset_files()["line_x.csv"])
    assert meta["env_options"] == {"reset_noise": 0.0, "max_steps": 30}
    assert meta["env_config"]["timing"]["max_steps"] == 30
    assert meta["seeds"] == [5, 6]
    assert meta["policy"] == "hover"


def test_trajectory_set_digest_changes_with_a_file(tmp_path):
    csv = tmp_path / "mine.csv"
    csv.write_text("x,y,z\n0,0,1\n1,0,1\n")
    first = provenance.trajectory_set(["line_x", str(csv)])
    assert first["files"][1] == {"name": "mine", "source": "file", "path": str(csv),
                                 "sha256": first["files"][1]["sha256"]}
    csv.write_text("x,y,z\n0,0,1\n1,0,1.001\n")
    second = provenance.trajectory_set(["line_x", str(csv)])
    assert second["files"][0] == first["files"][0]
    assert second["sha256"] != first["sha256"]


def test_compare_refuses_mixed_versions_unless_asked(result_json, tmp_path, capsys):
    other = json.loads(result_json.read_text())
    other["meta"]["benchmark_version"] = "v1"
    v1 = tmp_path / "v1.json"
    v1.write_text(json.dumps(other))
    unversioned = json.loads(result_json.read_text())
    del unversioned["meta"]["benchmark_version"]
    old = tmp_path / "old.json"
    old.write_text(json.dumps(unversioned))

    assert bench.main(["compare", str(result_json), str(result_json)]) == 0
    assert "| hover | crazyflie | v0 | 1 (" in capsys.readouterr().out  # results before vehicles: crazyflie
    for bad in (v1, old):
        assert bench.main(["compare", str(result_json), str(bad)]) == 2
        err = capsys.readouterr().err
        assert "different benchmark versions" in err and "--allow-mixed-versions" in err
    assert "unversioned" in err
    assert bench.main(["compare", str(result_json), str(v1), "--allow-mixed-versions"]) == 0
    out = capsys.readouterr().out
    assert "| hover | crazyflie | v1 |" in out and "Mixed benchmark versions (v0, v1)" in out


def test_compare_bad_file_is_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text("{\"rows\": []}")
    assert bench.main(["compare", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a QuadTrack result file" in err


def test_committed_leaderboard_matches_its_entries():
    text = leaderboard.leaderboard_markdown(ENTRIES)
    assert (ROOT / "docs" / "leaderboard.md").read_text(encoding="utf-8") == text, \
        "docs/leaderboard.md is stale: run `quadtrack-bench leaderboard`"
    # Each measured row's numbers are its common.json's summary.
    for entry in leaderboard.load_entries(ENTRIES):
        common = entry["loaded"].get("common")
        if common:
            s = common["summary"]
            row = next(line for line in text.splitlines() if f"| {entry['name']} |" in line)
            assert f"| {s['mean_cm']:.2f} | {s['beats_table_ii']} |" in row


def test_readme_shows_the_leaderboards_top_rows():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    block = readme.split("<!-- leaderboard:top")[1].split("<!-- /leaderboard:top -->")[0]
    rows = [line for line in block.splitlines() if line.startswith("|")]
    table = [line for line in (ROOT / "docs" / "leaderboard.md").read_text(encoding="utf-8").splitlines()
             if line.startswith("|")]
    assert len(rows) >= 4 and rows == table[: len(rows)], "README's top rows differ from docs/leaderboard.md"


def test_leaderboard_refuses_mixed_versions_and_check_sees_a_stale_file(tmp_path, capsys):
    entries = tmp_path / "lb"
    shutil.copytree(ENTRIES, entries)
    out = tmp_path / "leaderboard.md"
    assert bench.main(["leaderboard", "--entries", str(entries), "--out", str(out)]) == 0
    assert bench.main(["leaderboard", "--entries", str(entries), "--out", str(out), "--check"]) == 0
    common = entries / "baseline" / "common.json"
    data = json.loads(common.read_text())
    data["summary"]["mean_cm"] += 1.0
    common.write_text(json.dumps(data))
    assert bench.main(["leaderboard", "--entries", str(entries), "--out", str(out), "--check"]) == 1
    data["meta"]["benchmark_version"] = "v1"
    common.write_text(json.dumps(data))
    assert bench.main(["leaderboard", "--entries", str(entries), "--out", str(out)]) == 2
    assert "different benchmark versions" in capsys.readouterr().err
    assert bench.main(["leaderboard", "--entries", str(entries), "--out", str(out), "--allow-mixed-versions"]) == 0


def test_leaderboard_entry_must_cover_the_common_14(tmp_path, result_json, capsys):
    entry = tmp_path / "lb" / "mine"
    entry.mkdir(parents=True)
    shutil.copy(result_json, entry / "common.json")
    (entry / "entry.json").write_text(json.dumps({"name": "mine", "results": {"common": "common.json"}}))
    assert bench.main(["leaderboard", "--entries", str(tmp_path / "lb"), "--out", str(tmp_path / "x.md")]) == 2
    assert "must cover the 14 common trajectories" in capsys.readouterr().err
    assert len(names("common")) == 14


# ------------------------------------------------------------------ issue 23: faked or odd result files
def _one_line_error(capsys, *fragments):
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("quadtrack-bench: error: ") and "Traceback" not in err, err
    for f in fragments:
        assert f in err, err
    return err


def test_leaderboard_refuses_results_on_csvs_named_like_the_common_trajectories(tmp_path, capsys):
    """Issue 23 #6: 14 three-point CSVs named like the common trajectories, benched and added as
    an entry, ranked first. Their digests are not the dataset's: refused."""
    fakes = tmp_path / "fakes"
    fakes.mkdir()
    for name in names("common"):
        (fakes / f"{name}.csv").write_text("x,y,z\n0,0,1\n0.1,0,1\n0.2,0,1\n")
    results = bench.evaluate("baseline", sorted(fakes.glob("*.csv")), env_kwargs={"max_steps": 60})
    assert sorted(r.name for r in results) == sorted(names("common"))
    assert min(r.completion_rate for r in results) == 1.0  # it would rank first
    entry = tmp_path / "lb" / "fake"
    entry.mkdir(parents=True)
    bench.write_json(results, entry / "common.json", meta={"policy": "baseline"})
    (entry / "entry.json").write_text(json.dumps({"name": "fake", "results": {"common": "common.json"}}))
    out = tmp_path / "x.md"
    assert bench.main(["leaderboard", "--entries", str(tmp_path / "lb"), "--out", str(out)]) == 2
    _one_line_error(capsys, "results.common", "not flown on the shipped dataset", "source 'file'")
    assert not out.exists()


@pytest.mark.parametrize("set_name", ["common", "timed"])
@pytest.mark.parametrize("field, value", [("sha256", "0" * 64), ("source", "file")])
def test_leaderboard_refuses_an_entry_whose_recorded_digest_is_not_the_datasets(tmp_path, capsys, set_name, field,
                                                                                value):
    entries = tmp_path / "lb"
    shutil.copytree(ENTRIES / "baseline", entries / "baseline")
    result = entries / "baseline" / f"{set_name}.json"
    data = json.loads(result.read_text())
    data["meta"]["trajectory_set"]["files"][3][field] = value
    result.write_text(json.dumps(data))
    assert bench.main(["leaderboard", "--entries", str(entries), "--out", str(tmp_path / "x.md")]) == 2
    _one_line_error(capsys, f"results.{set_name}", "not flown on the shipped dataset")
    del data["meta"]["trajectory_set"]
    result.write_text(json.dumps(data))
    assert bench.main(["leaderboard", "--entries", str(entries), "--out", str(tmp_path / "x.md")]) == 2
    _one_line_error(capsys, "records no trajectory files")


def test_compare_tabulates_a_timed_result_per_speed(capsys):
    """Issue 23 #7: `compare A.json timed.json` was a KeyError traceback."""
    common, timed = ENTRIES / "baseline" / "common.json", ENTRIES / "baseline" / "timed.json"
    assert bench.main(["compare", str(common), str(timed)]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith(f"| {timed}")]
    data = json.loads(timed.read_text())
    assert [r.split(" | ")[0] for r in rows] == [f"| {timed} at {s} m/s" for s in data["results_by_speed"]]
    for row, (speed, speed_rows) in zip(rows, data["results_by_speed"].items()):
        mean = sum(r["schedule_error_mean_cm"] for r in speed_rows) / len(speed_rows)  # the schedule error
        assert f"| {len(speed_rows)} (" in row and f"| {mean:.2f} | n/m |" in row


def test_leaderboard_refuses_a_timed_file_as_another_set(tmp_path, capsys):
    entries = tmp_path / "lb"
    shutil.copytree(ENTRIES / "baseline", entries / "baseline")
    entry = json.loads((entries / "baseline" / "entry.json").read_text())
    entry["results"]["common"] = "timed.json"
    (entries / "baseline" / "entry.json").write_text(json.dumps(entry))
    assert bench.main(["leaderboard", "--entries", str(entries), "--out", str(tmp_path / "x.md")]) == 2
    _one_line_error(capsys, "results.common (timed.json) is a timed-mode file")


def test_compare_on_a_binary_or_malformed_file_names_it(tmp_path, capsys):
    """Issue 23 #15: a binary .json gave a UnicodeDecodeError message without the file."""
    binary = tmp_path / "blob.json"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff")
    assert bench.main(["compare", str(binary)]) == 2
    _one_line_error(capsys, str(binary), "not JSON text")
    odd = tmp_path / "odd.json"
    odd.write_text(json.dumps({"meta": {}, "rows": "x", "summary": {}}))
    assert bench.main(["compare", str(odd)]) == 2
    _one_line_error(capsys, str(odd), "malformed")


def test_leaderboard_refuses_placeholders_and_entries_with_nothing_measured(tmp_path, capsys):
    entries = tmp_path / "lb"
    shutil.copytree(ENTRIES, entries)
    out = tmp_path / "leaderboard.md"
    assert bench.main(["leaderboard", "--entries", str(entries), "--out", str(out)]) == 0
    held = entries / "held"
    held.mkdir()
    (held / "entry.json").write_text(json.dumps({"name": "to come", "status": "placeholder", "results": {}}))
    assert bench.main(["leaderboard", "--entries", str(entries), "--out", str(out), "--check"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "placeholder entries are not allowed" in err
    # an entry whose every measured cell is n/m (a common result with nothing in it) is refused too
    data = json.loads((entries / "baseline" / "common.json").read_text())
    data["summary"] = {k: None for k in data["summary"]}
    data["rows"] = [dict(r, mean_speed=None) for r in data["rows"]]
    (held / "common.json").write_text(json.dumps(data))
    (held / "entry.json").write_text(json.dumps({"name": "empty", "results": {"common": "common.json"}}))
    assert bench.main(["leaderboard", "--entries", str(entries), "--out", str(out), "--check"]) == 2
    assert "no measured cell" in capsys.readouterr().err
    # the committed entries have none such
    assert "placeholder" not in (ROOT / "docs" / "leaderboard.md").read_text(encoding="utf-8")


def test_leaderboard_procedural_column_reads_an_optional_procedural_json(tmp_path, capsys):
    entries = tmp_path / "lb"
    shutil.copytree(ENTRIES, entries)
    out = tmp_path / "leaderboard.md"
    row = lambda text: next(line for line in text.splitlines() if "| classical baseline |" in line)  # noqa: E731
    header = next(line for line in leaderboard.leaderboard_markdown(entries).splitlines() if line.startswith("| # |"))
    column = header.split(" | ").index("procedural-100 (completion, error cm)")
    if not (entries / "baseline" / "procedural.json").exists():
        assert row(leaderboard.leaderboard_markdown(entries)).split(" | ")[column] == "n/m"
    entry_file = entries / "baseline" / "entry.json"
    entry = json.loads(entry_file.read_text())
    entry["results"].pop("procedural", None)  # the optional file is then read when present
    entry_file.write_text(json.dumps(entry))
    (entries / "baseline" / "procedural.json").unlink(missing_ok=True)
    assert row(leaderboard.leaderboard_markdown(entries)).split(" | ")[column] == "n/m"
    fake = json.loads((ENTRIES / "baseline" / "procedural.json").read_text())  # the measured one, summary edited
    fake["summary"] = dict(fake["summary"], completion_rate=0.37, mean_cm=1.234)
    (entries / "baseline" / "procedural.json").write_text(json.dumps(fake))
    assert row(leaderboard.leaderboard_markdown(entries)).split(" | ")[column] == "37%, 1.23"
    fake["rows"] = fake["rows"][:10]  # not procedural:100
    (entries / "baseline" / "procedural.json").write_text(json.dumps(fake))
    assert bench.main(["leaderboard", "--entries", str(entries), "--out", str(out)]) == 2
    assert "must fly procedural:100" in capsys.readouterr().err


def test_remeasure_script_plans_every_recorded_command(tmp_path):
    """benchmarks/remeasure_leaderboard.py re-runs each entry's recorded commands into the entry's
    folder under --root; a command it cannot run (not quadtrack-bench) is listed, never dropped."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("remeasure", ROOT / "benchmarks" / "remeasure_leaderboard.py")
    remeasure = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(remeasure)
    entries = tmp_path / "lb"
    shutil.copytree(ENTRIES, entries)
    jobs, skipped = remeasure.plan(entries, None, list(remeasure.SETS), ["--max-steps", "5"])
    for entry in leaderboard.load_entries(entries):
        commands = entry["evaluation"]["commands"]
        for name in set(entry["results"]) & set(commands):
            planned = [j for j in jobs if j["entry"] == entry["folder"] and j["set"] == name]
            listed = [s for s in skipped if s.startswith(f"{entry['folder']}/{name}:")]
            assert len(planned) + len(listed) == 1, (entry["folder"], name)
        if any(j["entry"] == entry["folder"] for j in jobs):
            assert "procedural:100" in commands["procedural"]
    for j in jobs:
        assert j["out"].parent == entries / j["entry"] and j["argv"][-2:] == ["--max-steps", "5"]
        assert j["argv"][1:3] == ["-m", "quad_envs.bench"]
    with pytest.raises(SystemExit, match="unknown entries"):
        remeasure.plan(entries, ["nope"], ["common"], [])
