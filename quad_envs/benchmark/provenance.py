"""What a result was measured on: benchmark version, trajectory files and their digests, the
env's options and the seeds. :func:`quad_envs.benchmark.report.to_json` writes it into every
result's ``meta``; :mod:`quad_envs.benchmark.leaderboard` reads it back."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import platform
from pathlib import Path
from typing import Any, Mapping, Sequence

from quad_envs import dataset
from quad_envs._files import json_safe, sha256_file
from quad_envs.task.version import BENCHMARK_VERSION

UNVERSIONED = "unversioned"
"""The version read from a result JSON that records none (written before versions existed)."""


def _digest_lines(lines: Sequence[str]) -> str:
    return hashlib.sha256("".join(f"{line}\n" for line in lines).encode("utf-8")).hexdigest()


def trajectory_set(specs: Sequence[str]) -> dict[str, Any]:
    """The trajectories flown, each with the SHA-256 of its CSV, and one digest of the set
    (over the ``name sha256`` lines in order): equal digests mean the same waypoints."""
    from quad_envs.benchmark import procedural_set

    shipped = dataset.dataset_files()
    files = []
    for spec in specs:
        spec = str(spec)
        k = procedural_set.member_index(spec)
        if k is not None:  # a path of the procedural test set: the digest of its CSV text
            files.append({"name": procedural_set.member(k).name, "source": "procedural", "path": spec,
                          "sha256": procedural_set.member_sha256(k)})
            continue
        if spec in dataset.names():
            path, source = shipped[f"{spec}.csv"], "dataset"
        else:
            path, source = Path(spec), "file"
        files.append({"name": Path(spec).stem if source == "file" else spec, "source": source,
                      "path": spec if source == "file" else f"trajectories/{spec}.csv",
                      "sha256": sha256_file(path)})
    return {"sha256": _digest_lines([f"{f['name']} {f['sha256']}" for f in files]), "files": files}


def dataset_sha256() -> str:
    """One digest of the whole shipped dataset (``index.json`` and every CSV, by file name)."""
    files = dataset.dataset_files()
    return _digest_lines([f"{name} {sha256_file(path)}" for name, path in sorted(files.items())])


def config_dict(config) -> dict[str, Any]:
    """A frozen (nested) dataclass config as a plain JSON-safe dict."""
    if dataclasses.is_dataclass(config):
        return {f.name: config_dict(getattr(config, f.name)) for f in dataclasses.fields(config)}
    if isinstance(config, Mapping):
        return {str(k): config_dict(v) for k, v in config.items()}
    return json_safe(config)


NEUTRAL_ADDITIONS = {"domain_randomization": None, "vehicle": "crazyflie", "task.reference_mode": "waypoints", "task.reference_speed": 1.0,
                     "task.reference_accel": 5.0, "task.observe_reference_mode": False,
                     "task.observe_error_integral": False, "task.error_integral_tau": 0.5,
                     "task.observe_previous_action": False, "task.observe_feed_forward": False,
                     "task.observe_schedule_past_end": False}
"""Config fields added after v0 whose default leaves the v0 task as it was (off, or used only when
switched on): left out of the fingerprint while they hold that value; any other default changes it.
``reference_accel`` acts only in the timed mode, an opt-in variant; adding it (2026-12-15) changed
that mode's schedule, so timed results record it (``reference_accel`` in their JSON) and the
leaderboard's were re-measured. ``vehicle`` (2026-12-17) selects the MJCF; its default is the v0
model, whose digest the fingerprint holds as ``model_sha256``."""


def task_fingerprint() -> dict[str, str]:
    """Digests of what the benchmark version stands for: the default env config, the MJCF
    vehicle, the dataset and the procedural test set (its first 100 paths, the leaderboard's
    ``procedural:100``). ``tests/test_versioning.py`` pins them to :data:`BENCHMARK_VERSION`."""
    from quad_envs.benchmark import procedural_set
    from quad_envs.task.config import EnvConfig
    from quad_envs.task.model import model_path

    values = config_dict(EnvConfig())
    for dotted, neutral in NEUTRAL_ADDITIONS.items():
        *parents, name = dotted.split(".")
        holder = values
        for key in parents:
            holder = holder[key]
        if name in holder and holder[name] == neutral:
            del holder[name]
    cfg = json.dumps(values, sort_keys=True)
    return {"env_config_sha256": hashlib.sha256(cfg.encode("utf-8")).hexdigest(),
            "model_sha256": sha256_file(model_path()), "dataset_sha256": dataset_sha256(),
            "procedural_set_sha256": trajectory_set(procedural_set.member_specs(100))["sha256"]}


def hardware() -> str:
    """A short description of this machine: CPU model and core count (and the OS)."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()}"


def benchmark_meta(results) -> dict[str, Any]:
    """The provenance keys of a result JSON's ``meta`` for a list of TrajectoryResults."""
    import quad_envs

    options = [dict(getattr(r, "env_options", None) or {}) for r in results]
    configs = [getattr(r, "env_config", None) for r in results]
    meta: dict[str, Any] = {
        "benchmark_version": BENCHMARK_VERSION,
        "env_id": quad_envs.ENV_ID,
        "quadtrack_version": quad_envs.__version__,
        "trajectory_set": trajectory_set([r.spec for r in results]),
        "env_options": options[0] if options else {},
        "env_config": configs[0] if configs else None,
        "seeds": sorted({e.seed for r in results for e in r.episodes}),
        "vehicle": vehicle_of_config(configs[0] if configs else None),
    }
    procedural = _procedural_set_meta([r.spec for r in results])
    if procedural:
        meta["procedural_set"] = procedural
    if any(o != options[0] for o in options) or any(c != configs[0] for c in configs):
        meta["env_options_by_trajectory"] = {r.name: o for r, o in zip(results, options)}
        meta["env_config_by_trajectory"] = {r.name: c for r, c in zip(results, configs)}
    return json_safe(meta)


def vehicle_of_config(config: Mapping[str, Any] | None) -> dict[str, str]:
    """``{"name", "sha256"}`` of the vehicle a result's env config flew (the default if it names none)."""
    from quad_envs.task.model import DEFAULT_VEHICLE, vehicle_record

    name = (config or {}).get("vehicle") or DEFAULT_VEHICLE
    return vehicle_record(name)


def result_vehicle(data: Mapping[str, Any]) -> str:
    """The vehicle a loaded result JSON was flown on: ``meta.vehicle.name``, else ``crazyflie``
    (results written before vehicles existed were all flown on it)."""
    from quad_envs.task.model import DEFAULT_VEHICLE

    meta = data.get("meta") if isinstance(data, Mapping) else None
    vehicle = meta.get("vehicle") if isinstance(meta, Mapping) else None
    name = vehicle.get("name") if isinstance(vehicle, Mapping) else None
    return str(name) if name else DEFAULT_VEHICLE


def _procedural_set_meta(specs: Sequence[str]) -> dict[str, Any] | None:
    """How the procedural test-set paths among ``specs`` were drawn, and their set's digest."""
    from quad_envs.benchmark import procedural_set

    members = [str(s) for s in specs if procedural_set.member_index(str(s)) is not None]
    if not members:
        return None
    return {"n_paths": len(members), "namespace": procedural_set.PROCEDURAL_SET_NAMESPACE,
            "seed_sequence_entropy": str(procedural_set.PROCEDURAL_SET_ENTROPY), "spawn_keys": "(k,) for path k",
            "sha256": trajectory_set(members)["sha256"]}


def result_version(data: Mapping[str, Any]) -> str:
    """The benchmark version a loaded result JSON records (:data:`UNVERSIONED` if none)."""
    meta = data.get("meta") if isinstance(data, Mapping) else None
    version = meta.get("benchmark_version") if isinstance(meta, Mapping) else None
    return str(version) if version else UNVERSIONED
