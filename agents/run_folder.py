"""A training run's folder: file names, run.json, versions and hardware, and checkpoints that are
kept safe and verified.

Checkpoints. Every checkpoint write records the SHA-256 of the files it writes (the SB3 model
``checkpoint.zip`` and the pickled running statistics ``vecnormalize.pkl``) in
``checkpoint.json``. Both files are unpickled when loaded, which can run code, so export and
``--resume`` load one only if its digest is the one recorded (or the user passes
``--trust-checkpoint``). Before a new checkpoint is written, the current one is copied to
``checkpoint.prev.zip`` / ``vecnormalize.prev.pkl`` / ``checkpoint.prev.json``, so that a kill at
any moment leaves at least one intact checkpoint; ``--resume --resume-previous`` continues from
the previous one when the latest is damaged. All writes are atomic (quad_envs._files).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from quad_envs._files import atomic_write, sha256_file, write_json

SB3_CHECKPOINT = "checkpoint.zip"
VECNORMALIZE = "vecnormalize.pkl"
CHECKPOINT_INFO = "checkpoint.json"
RUN_INFO = "run.json"
POLICY = "policy.npz"


class RunFolderError(ValueError):
    """A run folder's file is missing, damaged or untrusted; the message is one line naming it."""


@dataclass(frozen=True)
class CheckpointFiles:
    """The files of one checkpoint: the info file (checkpoint.json) and the data files it vouches
    for, as (role, file name) pairs in write order."""

    info: str
    data: tuple[tuple[str, str], ...]
    unpickled: bool = True
    """whether loading unpickles the data files (which can run code)"""

    @property
    def model(self) -> str:
        """The main data file (the SB3 model, the JAX training state)."""
        return self.data[0][1]

    @property
    def vecnormalize(self) -> str:
        return dict(self.data)["vecnormalize"]

    def data_paths(self, out: Path) -> dict[str, Path]:
        return {role: out / name for role, name in self.data}

    def write_order(self, out: Path) -> tuple[Path, ...]:
        """The data files, then the info that vouches for them."""
        return (*self.data_paths(out).values(), out / self.info)


JAX_CHECKPOINT = "jax_checkpoint.npz"
LATEST = CheckpointFiles(CHECKPOINT_INFO, (("model", SB3_CHECKPOINT), ("vecnormalize", VECNORMALIZE)))
PREVIOUS = CheckpointFiles("checkpoint.prev.json", (("model", "checkpoint.prev.zip"),
                                                    ("vecnormalize", "vecnormalize.prev.pkl")))
JAX_LATEST = CheckpointFiles(CHECKPOINT_INFO, (("state", JAX_CHECKPOINT),), unpickled=False)
JAX_PREVIOUS = CheckpointFiles("checkpoint.prev.json", (("state", "jax_checkpoint.prev.npz"),), unpickled=False)
CHECKPOINTS = {"sb3": (LATEST, PREVIOUS), "jax": (JAX_LATEST, JAX_PREVIOUS)}
"""(latest, previous) checkpoint files of each learner."""
LOCK = ".quadtrack-train.lock"
"""Held (flock) by the process training in a run folder, for its whole life."""


def now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def default_out() -> Path:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    out, k = Path("runs") / stamp, 1
    while out.exists():
        k += 1
        out = Path("runs") / f"{stamp}-{k}"
    return out


def new_run_problem(out: Path, locked: bool = False) -> str | None:
    """Why ``out`` cannot receive a new run, or None. A new run goes into a new or empty folder
    (a lock file alone counts as empty), so that nothing of the user's is overwritten.
    ``locked``: this process holds the folder's lock (so it is not asked)."""
    if out.exists() and not out.is_dir():
        return f"--out {out} is a file, not a folder"
    busy = None if locked else in_use(out)
    if busy:
        return busy
    if (out / RUN_INFO).exists() or (out / CHECKPOINT_INFO).exists():
        return f"{out} already holds a run; pass --resume to continue it or choose another --out"
    try:
        foreign = out.is_dir() and any(p.name != LOCK for p in out.iterdir())
    except OSError as exc:
        return f"--out {out}: cannot list it ({exc.strerror or exc})"
    if foreign:
        return (f"--out {out} is not empty and holds no quadtrack-train run; choose a new or empty folder "
                "(files there would be overwritten)")
    return None


def _in_use_message(out: Path, holder: str) -> str:
    return (f"{out} is in use by another quadtrack-train{f' (pid {holder})' if holder.isdigit() else ''}; "
            "wait for it to end or choose another --out")


def in_use(out: Path) -> str | None:
    """Why ``out`` is in use (another process holds its lock), or None; creates nothing."""
    try:
        import fcntl

        with open(out / LOCK) as f:
            try:
                fcntl.flock(f, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except OSError:
                return _in_use_message(out, f.read().strip())
    except (ImportError, OSError):  # not POSIX, no lock file, unreadable
        return None
    return None


def lock_run_folder(out: Path):
    """Create ``out`` and lock it for this process: an exclusive ``flock`` on its lock file,
    held while the returned file is open. The kernel releases it when the process ends, also
    on kill -9, so a killed run's folder resumes. RunFolderError if another process holds it."""
    out.mkdir(parents=True, exist_ok=True)
    handle = open(out / LOCK, "a+")
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        return handle
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.seek(0)
        holder = handle.read().strip()
        handle.close()
        raise RunFolderError(_in_use_message(out, holder)) from None
    handle.seek(0)
    handle.truncate()
    handle.write(f"{os.getpid()}\n")
    handle.flush()
    return handle


def read_json(path: Path) -> dict:
    """A JSON object file; RunFolderError (one line naming the file) if it is unreadable or damaged."""
    try:
        with open(path) as f:
            data = json.load(f)
    except FileNotFoundError:
        raise RunFolderError(f"{path} is missing") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise RunFolderError(f"{path} is damaged or unreadable ({' '.join(str(exc).split())})") from None
    if not isinstance(data, dict):
        raise RunFolderError(f"{path} is damaged: expected a JSON object, got {type(data).__name__}")
    return data


def has_checkpoint(out: Path, files: CheckpointFiles = LATEST) -> bool:
    return all(p.is_file() for p in files.write_order(out))


# ============================================================================ writing
def _copy_checkpoint(out: Path, src: CheckpointFiles, dst: CheckpointFiles) -> None:
    for a, b in zip(src.write_order(out), dst.write_order(out)):
        data = a.read_bytes()
        atomic_write(b, lambda f, data=data: f.write(data))


def resumed_time_share(info: dict) -> float:
    """The time budget's share a checkpoint's run had done (``schedule_time_share``, in [0, 1]); 0 for
    checkpoints written before it was kept, whose time-based schedules restart on resume."""
    share = info.get("schedule_time_share", 0.0)
    if isinstance(share, bool) or not isinstance(share, (int, float)) or not 0.0 <= share <= 1.0:
        return 0.0
    return float(share)


def write_checkpoint(out: Path, savers: dict[str, Callable], info: dict, learner: str = "sb3") -> dict:
    """Write a checkpoint of ``learner``: ``savers[role](file)`` writes each data file of its
    :data:`CHECKPOINTS` entry; ``info`` goes to checkpoint.json with their digests. The current
    checkpoint, if intact (copying loads nothing), first becomes the previous one. Returns the
    info written."""
    latest, previous = CHECKPOINTS[learner]
    if verify_checkpoint(out, latest, trust=True, quiet=True) is not None:
        _copy_checkpoint(out, latest, previous)
    paths = latest.data_paths(out)
    for role, path in paths.items():
        atomic_write(path, savers[role])
    info = dict(info, files=[p.name for p in paths.values()],
                sha256={role: sha256_file(path) for role, path in paths.items()})
    write_json(out / latest.info, info)
    return info


# ============================================================================ verifying
def verify_checkpoint(out: Path, files: CheckpointFiles = LATEST, trust: bool = False,
                      quiet: bool = False) -> dict | None:
    """The checkpoint info of ``files`` in ``out`` if its files are intact and the ones this
    program recorded (their SHA-256 equals the one in the info file). Otherwise RunFolderError
    naming the file and the problem, or None with ``quiet``. ``trust`` accepts files without a
    recorded digest (run folders written before digests were recorded) and, for files that are
    not unpickled (the JAX state, whose values the learner checks), files that do not match it."""
    verb = "unpickle" if files.unpickled else "load"
    try:
        info_path = out / files.info
        info = read_json(info_path)
        if isinstance(info.get("num_timesteps"), bool) or not isinstance(info.get("num_timesteps"), int):
            raise RunFolderError(f"{info_path} is damaged: no integer num_timesteps")
        digests = info.get("sha256")
        for role, path in files.data_paths(out).items():
            if not path.is_file():
                raise RunFolderError(f"{path} is missing")
            if isinstance(digests, dict) and role in digests:
                if sha256_file(path) != digests[role] and not (trust and not files.unpickled):
                    raise RunFolderError(f"{path} does not match the SHA-256 recorded in {info_path} "
                                         f"(truncated, damaged or replaced); refusing to {verb} it")
            elif not trust:
                risk = "unpickling can run code" if files.unpickled else "its weights and counters could be anything"
                raise RunFolderError(f"{info_path} records no SHA-256 for {path.name}, so it cannot be verified as "
                                     f"written by quadtrack-train; {risk}: pass --trust-checkpoint "
                                     "if you trust this run folder")
        return info
    except RunFolderError:
        if quiet:
            return None
        raise


def resume_checkpoint(out: Path, previous: bool, trust: bool, learner: str = "sb3") -> dict:
    """The checkpoint info to resume from (the latest, or with ``previous`` the previous one,
    which then replaces the latest); RunFolderError with a one-line reason otherwise, which
    names an intact previous checkpoint when there is one. A latest checkpoint cut by a kill
    while it was written, whose previous one is the checkpoint its info still names (same step
    count), resumes from that previous one: nothing is lost."""
    latest, older_files = CHECKPOINTS[learner]
    if previous:
        info = verify_checkpoint(out, older_files, trust)
        _copy_checkpoint(out, older_files, latest)
        return info
    try:
        return verify_checkpoint(out, latest, trust)
    except RunFolderError as exc:
        older = verify_checkpoint(out, older_files, trust, quiet=True)
        if older is None:
            raise
        try:
            named = read_json(out / latest.info).get("num_timesteps")
        except RunFolderError:
            named = None
        if named == older["num_timesteps"]:  # the kill came between a data file and its info
            _copy_checkpoint(out, older_files, latest)
            return older
        raise RunFolderError(f"{exc}; the previous checkpoint ({older['num_timesteps']:,} steps, "
                             f"{older_files.model}) is intact: add --resume-previous to continue from it") from None


def trusted_model_files(zip_path: Path, vecnormalize: Path | None, trust: bool) -> tuple[dict | None, Path]:
    """For export: (checkpoint info, statistics path) of a checkpoint ``zip_path`` whose digest
    (and that of the statistics, beside it or at ``vecnormalize``) is recorded in its run
    folder's checkpoint info; RunFolderError if not, unless ``trust`` (info then may be None)."""
    folder = zip_path.parent
    files = next((f for f in (LATEST, PREVIOUS) if f.model == zip_path.name), None)
    vn_path = Path(vecnormalize) if vecnormalize is not None else folder / (files or LATEST).vecnormalize
    if files is None:
        if trust:
            return None, vn_path
        raise RunFolderError(f"{zip_path} is not the checkpoint of a quadtrack-train run folder ({SB3_CHECKPOINT}); "
                             "unpickling it can run code: pass --trust-checkpoint if you trust it")
    if trust:
        return verify_checkpoint(folder, files, trust=True, quiet=True), vn_path
    info = verify_checkpoint(folder, files)
    if vn_path != folder / files.vecnormalize and sha256_file(vn_path) != info["sha256"]["vecnormalize"]:
        raise RunFolderError(f"{vn_path} is not the statistics recorded in {folder / files.info}; "
                             "pass --trust-checkpoint if you trust it")
    return info, vn_path


def read_verified(path: Path, digest: str | None) -> bytes:
    """The bytes of ``path``, checked against ``digest`` (when given) after reading, so that what
    is unpickled is exactly what was verified."""
    import hashlib

    data = path.read_bytes()
    if digest is not None and hashlib.sha256(data).hexdigest() != digest:
        raise RunFolderError(f"{path} changed since it was verified; refusing to unpickle it")
    return data


# ============================================================================ run.json
def versions() -> dict[str, str | None]:
    from importlib import metadata

    import quad_envs

    out: dict[str, str | None] = {"python": platform.python_version(), "quad_envs": quad_envs.__version__}
    for dist in ("quadtrack", "stable-baselines3", "torch", "jax", "jaxlib", "optax", "mujoco", "mujoco-mjx", "gymnasium", "numpy"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    out["git_commit"] = _git_commit(Path(quad_envs.__file__).resolve().parent.parent)
    return out


def _git_commit(folder: Path) -> str | None:
    if not (folder / ".git").exists():
        return None
    import subprocess

    try:
        res = subprocess.run(["git", "-C", str(folder), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        return res.stdout.strip() or None if res.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def hardware(torch_device=None) -> dict[str, Any]:
    """The machine a run trains on, as run.json records it: the host (CPU model and cores), the
    JAX devices when JAX is in use, and with ``torch_device`` torch's device and threads."""
    from quad_envs.benchmark.provenance import hardware as host

    info: dict[str, Any] = {"host": host(), "platform": platform.platform(), "machine": platform.machine(),
                            "node": platform.node(), "cpu_count": os.cpu_count()}
    if "jax" in sys.modules:  # the JAX learner, the mjx backend or --backend auto's GPU check
        try:
            import jax

            info["jax_devices"] = [f"{d.platform}:{getattr(d, 'device_kind', '')}" for d in jax.local_devices()]
        except Exception as exc:  # JAX without a usable backend
            info["jax_devices"] = f"unavailable ({type(exc).__name__})"
    else:
        info["jax_devices"] = "not initialised (cpu backend chosen explicitly)"
    if torch_device is not None:
        import torch

        info.update(torch_device=str(torch_device), torch_threads=torch.get_num_threads(),
                    gpu=torch.cuda.get_device_name(0) if torch.cuda.is_available() else None)
    return info


def write_run_info(out: Path, run: dict) -> None:
    write_json(out / RUN_INFO, run)


__all__ = ["CHECKPOINTS", "CHECKPOINT_INFO", "JAX_CHECKPOINT", "JAX_LATEST", "JAX_PREVIOUS", "LATEST",
           "LOCK", "POLICY", "PREVIOUS", "RUN_INFO", "RunFolderError", "SB3_CHECKPOINT", "lock_run_folder", "new_run_problem",
           "VECNORMALIZE", "default_out", "has_checkpoint", "hardware", "now", "read_json", "read_verified",
           "resume_checkpoint", "trusted_model_files", "verify_checkpoint", "versions", "write_checkpoint",
           "write_run_info"]
