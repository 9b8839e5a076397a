"""Batches: ``zpt transfer DIR`` and ``zpt rig DIR`` over a folder of characters and several clips.

A directory as the TARGET of ``zpt transfer`` or ``zpt rig`` (:mod:`zptlib.pipeline.cli`) is a batch:

- **jobs**: every mesh file of the directory (:data:`MESH_SUFFIXES`, the formats
  :mod:`zptlib.io.meshio` reads; sorted; hidden files skipped; subdirectories with ``recursive``) is
  a character (:func:`list_targets`). ``transfer`` makes one job per character and clip, written to
  ``OUT/<character>/<clip>/`` exactly as the single-file command writes its ``--out``
  (:func:`transfer_jobs`); ``rig`` one job per character, ``OUT/<character>.glb`` with every clip
  (:func:`rig_jobs`). ``<character>`` is the file's path under the directory without its suffix.
- **workers**: :func:`run_batch` runs the jobs in this process (one worker) or in ``workers``
  processes of the ``spawn`` context, fed by ``imap_unordered``; each worker sets torch to one thread
  and loads the modules once (:func:`_init_worker`), and keeps the clips it resolved. One character's
  preparation (its shape-code fit) is done by one worker at a time (a lock per character), so its
  other clips read the fitted code from the shape cache instead of fitting it again.
- **resumable**: a job writes into a hidden staging directory beside its outputs and then renames
  each file into place, its completion record last (``transfer.json`` for ``transfer``, the GLB for
  ``rig``), so a killed run never leaves a half file under a final name, nor a record of a job whose
  files are not all there. After its outputs a job records the options it was made with
  (:func:`job_options`: the shared settings, its own clip's pose source, a file's or an array's
  content by its SHA-256) in a sidecar, ``OUT/<character>/<clip>.options.json`` or
  ``OUT/<character>.options.json`` (:func:`options_path`), written atomically; the old one is removed
  before new outputs are renamed into place. A job is skipped only when its outputs are complete
  (:func:`is_complete`) **and** its recorded options are this run's; one made with other options
  (or with none recorded) is redone, its summary status ``redone: options changed`` (or ``redone:
  options not recorded``). ``force`` redoes every job. A mesh edited in place is not detected:
  pass ``--force``.
- **summary**: every job ends ``done``, ``skipped``, ``refused`` (the kit's user errors, e.g. a mesh
  that is not a biped, :data:`USER_ERRORS`) or ``failed`` (anything else: a bug, its traceback in
  ``OUT/errors.log``); neither stops the batch. :func:`write_summary` writes ``OUT/summary.csv``
  (:data:`SUMMARY_COLUMNS`; a done job that replaced outputs of other options has the status
  ``redone: <why>`` there, and counts as done); the command prints :meth:`BatchResult.line` and exits with
  :attr:`BatchResult.exit_status`: 0 when every job is done or skipped, 1 when any was refused or
  failed.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import shutil
import struct
import time
import traceback
import zlib
from dataclasses import dataclass, field, fields, is_dataclass, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from zptlib.io.meshio import SUPPORTED_FORMATS
from zptlib.pipeline.config import SourcePose, TransferConfig

__all__ = [
    "MESH_SUFFIXES",
    "STATUSES",
    "SUMMARY_COLUMNS",
    "USER_ERRORS",
    "OPTIONS_SUFFIX",
    "Job",
    "JobResult",
    "BatchResult",
    "TransferSettings",
    "RigSettings",
    "list_targets",
    "transfer_jobs",
    "rig_jobs",
    "staging_dir",
    "is_complete",
    "options_path",
    "job_options",
    "recorded_options",
    "execute",
    "run_batch",
    "write_summary",
    "write_error_log",
]

#: File suffixes of a batch's characters: the formats :mod:`zptlib.io.meshio` reads.
MESH_SUFFIXES = tuple(f".{e}" for e in SUPPORTED_FORMATS)
#: A job's end: posed and written, complete already, refused (a user error), failed (anything else).
STATUSES = ("done", "skipped", "refused", "failed")
#: The columns of ``OUT/summary.csv``.
SUMMARY_COLUMNS = ("target", "clip", "status", "message", "seconds", "outputs")
#: The errors :func:`zptlib.pipeline.cli.main` reports as the user's: a job raising one is ``refused``.
USER_ERRORS = (ValueError, FileNotFoundError, FileExistsError, IsADirectoryError, PermissionError)
#: Locks shared by the worker processes; a character's is ``crc32(path) % _LOCKS``.
_LOCKS = 32
#: The suffix of a job's options record (:func:`options_path`).
OPTIONS_SUFFIX = ".options.json"
#: The layout of the options record; a record of another layout counts as other options.
_OPTIONS_FORMAT = 1


@dataclass(frozen=True)
class Job:
    """One job of a batch.

    Attributes
    ----------
    target : the character's mesh file.
    name : its path under the batch's directory without the suffix (``robot``, ``team/robot``).
    clips : the clip of a ``transfer`` job (one), the clips of a ``rig`` job (any number).
    out : a ``transfer`` job's output directory (``OUT/<name>/<clip>``), a ``rig`` job's GLB
        (``OUT/<name>.glb``).
    """

    target: Path
    name: str
    clips: tuple[str, ...]
    out: Path


@dataclass(frozen=True)
class JobResult:
    """How a job ended: ``status`` (one of :data:`STATUSES`), a one-line ``message`` (the notes, or
    why it was refused or failed), wall ``seconds``, the ``outputs`` in place, a failure's
    traceback (``detail``), and for a done job that replaced earlier outputs it could not trust,
    why (``redone``: ``"options changed"``, ``"options not recorded"``; empty otherwise)."""

    job: Job
    status: str
    message: str = ""
    seconds: float = 0.0
    outputs: tuple[Path, ...] = ()
    detail: str = field(default="", repr=False)
    redone: str = ""


@dataclass
class BatchResult:
    """What :func:`run_batch` did: one :class:`JobResult` per job in the jobs' order, and the wall time."""

    results: list[JobResult]
    seconds: float = 0.0

    def counts(self) -> dict[str, int]:
        """Jobs per status (every status of :data:`STATUSES`, in that order)."""
        return {s: sum(r.status == s for r in self.results) for s in STATUSES}

    @property
    def exit_status(self) -> int:
        """0 when every job is done or skipped, 1 when any was refused or failed."""
        return 0 if all(r.status in ("done", "skipped") for r in self.results) else 1

    def line(self) -> str:
        """The one-line summary the command prints."""
        c = self.counts()
        return (
            f"{len(self.results)} jobs: "
            + ", ".join(f"{n} {s}" for s, n in c.items())
            + f" in {self.seconds:.1f} s"
        )


@dataclass(frozen=True)
class TransferSettings:
    """What every job of a ``zpt transfer`` batch shares.

    Attributes
    ----------
    config : the :class:`TransferConfig` (``skeleton="auto"`` is resolved per character).
    poses : ``((clip name, pose source), ...)`` as :func:`zptlib.pipeline.cli.pose_and_stem` gives them.
    frames : frames of every clip (a slice or indices; None: all).
    pose_checkpoint : a pose-deformation checkpoint (None: the committed one).
    fmt : ``"obj"``, ``"ply"`` or ``"rigged"``.
    write_frames : write the per-frame meshes.
    preview : also write ``preview.png``.
    fps : frames per second of the GLBs (None: the clip's).
    """

    config: TransferConfig
    poses: tuple[tuple[str, object], ...]
    frames: object = None
    pose_checkpoint: str | None = None
    fmt: str = "obj"
    write_frames: bool = True
    preview: bool = False
    fps: float | None = None


@dataclass(frozen=True)
class RigSettings:
    """What every job of a ``zpt rig`` batch shares: the :class:`TransferConfig`
    (:func:`zptlib.pipeline.cli.rig_config`), the ``sources`` ``((clip name, pose source), ...)``
    (:func:`zptlib.pipeline.cli.rig_sources`), the ``frames`` of every clip and ``bvh`` (also one BVH
    per clip beside the GLB)."""

    config: TransferConfig
    sources: tuple[tuple[str, object], ...] = ()
    frames: object = None
    bvh: bool = False


# --------------------------------------------------------------------------------------------------
# Jobs and their outputs
# --------------------------------------------------------------------------------------------------


def _inside(path: Path, folder: Path) -> bool:
    try:
        path.resolve().relative_to(folder.resolve())
        return True
    except ValueError:
        return False


def list_targets(directory, *, recursive: bool = False, exclude=None) -> list[Path]:
    """The character files of a batch: the files of ``directory`` with a suffix of
    :data:`MESH_SUFFIXES` (any case), sorted, hidden ones (``.name``) skipped.

    Parameters
    ----------
    directory : the folder.
    recursive : also the files of its subdirectories (hidden ones skipped).
    exclude : a folder whose files are left out (the batch's output directory, when it is inside).

    Raises
    ------
    ValueError
        No mesh file: ``"DIR: no mesh files (...)"``.
    """
    root = Path(directory)
    if not root.is_dir():
        raise ValueError(f"{root} is not a directory")
    candidates = root.rglob("*") if recursive else root.iterdir()
    out = []
    for p in candidates:
        rel = p.relative_to(root).parts
        if any(part.startswith(".") for part in rel) or not p.is_file():
            continue
        if p.suffix.lower() not in MESH_SUFFIXES or (exclude is not None and _inside(p, Path(exclude))):
            continue
        out.append(p)
    if not out:
        where = (
            "in it or its subdirectories" if recursive else "in it; --recursive searches its subdirectories"
        )
        raise ValueError(f"{root}: no mesh files ({', '.join(MESH_SUFFIXES)}) {where}")
    return sorted(out, key=lambda p: p.relative_to(root).as_posix())


def _names(targets, root: Path) -> list[str]:
    names = [Path(t).relative_to(root).with_suffix("").as_posix() for t in targets]
    seen: dict[str, Path] = {}
    for n, t in zip(names, targets):
        if n in seen:
            raise ValueError(f"{seen[n]} and {t} would write the same outputs ({n}): rename one")
        seen[n] = t
    return names


def transfer_jobs(targets, root, clips, out) -> list[Job]:
    """One ``transfer`` job per target and clip, character by character: ``OUT/<name>/<clip>/``."""
    root, out = Path(root), Path(out)
    return [Job(Path(t), n, (c,), out / n / c) for t, n in zip(targets, _names(targets, root)) for c in clips]


def rig_jobs(targets, root, clips, out) -> list[Job]:
    """One ``rig`` job per target with every clip: ``OUT/<name>.glb``."""
    root, out = Path(root), Path(out)
    return [Job(Path(t), n, tuple(clips), out / f"{n}.glb") for t, n in zip(targets, _names(targets, root))]


def staging_dir(job: Job) -> Path:
    """The hidden directory beside a job's outputs it writes into before renaming them into place."""
    return job.out.with_name(f".{job.out.name}.partial")


def _glb_json(path: Path) -> dict | None:
    """The JSON chunk of a whole GLB file, or None (missing, truncated, not a GLB)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(20)
            if len(head) < 20:
                return None
            magic, _, length, chunk, kind = struct.unpack("<4sIIII", head)
            if magic != b"glTF" or kind != 0x4E4F534A or length != path.stat().st_size:
                return None
            return json.loads(fh.read(chunk))
    except (OSError, ValueError):
        return None


def _rig_outputs(job: Job, settings: RigSettings) -> list[Path]:
    from zptlib.pipeline.outputs import rig_paths

    return rig_paths(job.out, job.clips, settings.bvh)


def is_complete(job: Job, settings) -> bool:
    """Whether a job's outputs are all in place and whole, so the job can be skipped.

    A ``transfer`` job: its ``transfer.json`` reads, names the job's clip, format and method, and every
    file the command writes for its frame count is there and listed, the GLB whole. A ``rig`` job: its
    GLB is whole and holds exactly the job's clips, in order, and with ``bvh`` every BVH is there.
    """
    if isinstance(settings, RigSettings):
        gltf = _glb_json(job.out)
        if gltf is None or [a.get("name") for a in gltf.get("animations", [])] != list(job.clips):
            return False
        return all(p.is_file() and p.stat().st_size > 0 for p in _rig_outputs(job, settings)[1:])
    from zptlib.pipeline.outputs import output_paths

    clip = job.clips[0]
    try:
        record = json.loads((job.out / "transfer.json").read_text())
        listed = set(record["files"]) | {"transfer.json"}
        n = int(record["frames"])
    except (OSError, ValueError, KeyError, TypeError):
        return False
    if (record.get("pose"), record.get("format"), record.get("method")) != (
        clip,
        settings.fmt,
        settings.config.method,
    ):
        return False
    expected = output_paths(job.out, clip, n, settings.fmt, settings.write_frames, settings.preview)
    if not all(p.name in listed and p.is_file() and p.stat().st_size > 0 for p in expected):
        return False
    return _glb_json(job.out / f"{clip}.glb") is not None


def options_path(job: Job, settings) -> Path:
    """A job's options record, beside its outputs: ``OUT/<character>/<clip>.options.json`` (a
    ``transfer`` job, next to its directory) or ``OUT/<character>.options.json`` (a ``rig`` job)."""
    stem = job.out.stem if isinstance(settings, RigSettings) else job.out.name
    return job.out.with_name(stem + OPTIONS_SUFFIX)


@lru_cache(maxsize=256)
def _file_digest(path: str, size: int, mtime_ns: int) -> str:
    """SHA-256 of a file, cached by its size and time (a batch checks every job against it)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _jsonable(value):
    """``value`` as JSON data that compares equal exactly when the option is the same: dataclasses
    by their fields, arrays and files by their content (SHA-256), slices by their bounds."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return f if math.isfinite(f) else repr(f)  # JSON has no NaN or infinity
    if isinstance(value, Path):
        p = value.resolve()
        try:
            st = p.stat()
            return f"file {p} sha256:{_file_digest(str(p), st.st_size, st.st_mtime_ns)}"
        except OSError:  # missing or unreadable: the job itself reports it
            return f"file {p} (unreadable)"
    if isinstance(value, slice):
        return f"slice({value.start}, {value.stop}, {value.step})"
    if hasattr(value, "detach") and hasattr(value, "numpy"):  # a torch tensor
        value = value.detach().cpu().numpy()
    if isinstance(value, np.ndarray):
        a = np.ascontiguousarray(value)
        digest = hashlib.sha256(a.tobytes()).hexdigest()
        return f"array {a.dtype} {'x'.join(map(str, a.shape))} sha256:{digest}"
    if is_dataclass(value) and not isinstance(value, type):
        return {f.name: _jsonable(getattr(value, f.name)) for f in fields(value)}
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return repr(value)


def job_options(job: Job, settings) -> dict:
    """The options a job's outputs depend on, as the JSON its record holds (:func:`options_path`).

    Every field of the settings (the :class:`TransferConfig` field by field), a ``transfer`` job's
    own clip's pose source instead of every clip's (adding a clip to a batch redoes no other job);
    a pose file, a ``--motion-from`` source or a ``pose_checkpoint`` by its content, an array (a
    pose read from a file) by its SHA-256. ``workers`` and ``force`` are not options of a job.
    """
    values = {f.name: getattr(settings, f.name) for f in fields(settings)}
    if isinstance(settings, RigSettings):
        kind = "rig"
    else:
        kind = "transfer"
        del values["poses"]
        values["pose"] = dict(settings.poses).get(job.clips[0])
        if values.get("pose_checkpoint"):
            values["pose_checkpoint"] = Path(values["pose_checkpoint"])
    record = {"format": _OPTIONS_FORMAT, "kind": kind, "clips": list(job.clips), "options": _jsonable(values)}
    return json.loads(json.dumps(record))  # as it reads back: lists for tuples, string keys


def recorded_options(job: Job, settings) -> dict | None:
    """The options record of a job's outputs (None: no record, or one that does not read)."""
    try:
        record = json.loads(options_path(job, settings).read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None


def _write_options(job: Job, settings) -> Path:
    """Record a job's options beside its outputs, atomically (a temporary file renamed)."""
    path = options_path(job, settings)
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text(json.dumps(job_options(job, settings), indent=1) + "\n")
    os.replace(tmp, path)
    return path


def _changed(old, new, prefix: str = "") -> list[str]:
    """The dotted names of the options that differ between two records' ``options``."""
    if isinstance(old, dict) and isinstance(new, dict):
        keys = list(new) + [k for k in old if k not in new]
        return [c for k in keys for c in _changed(old.get(k), new.get(k), f"{prefix}{k}.")]
    return [] if old == new else [prefix[:-1] or "options"]


def _resume(job: Job, settings) -> tuple[bool, str, list[str]]:
    """Whether a job can be skipped, else why it is redone (empty: nothing trustworthy was there)
    and the options that changed."""
    complete = is_complete(job, settings)
    recorded, current = recorded_options(job, settings), job_options(job, settings)
    if recorded == current:
        return complete, "", []
    if recorded is not None:
        same_layout = all(recorded.get(k) == current[k] for k in ("format", "kind"))
        changed = _changed(recorded.get("options"), current["options"]) if same_layout else ["options"]
        if recorded.get("clips") != current["clips"]:
            changed.insert(0, "clips")
        return False, "options changed", changed
    return False, ("options not recorded" if complete else ""), []


def _outputs_of(job: Job, settings) -> tuple[Path, ...]:
    """The outputs of a complete job (what :func:`is_complete` checked)."""
    if isinstance(settings, RigSettings):
        return tuple(_rig_outputs(job, settings))
    record = json.loads((job.out / "transfer.json").read_text())
    return tuple(job.out / n for n in record["files"]) + (job.out / "transfer.json",)


def _previous_outputs(job: Job, settings) -> list[Path]:
    """The files an earlier run of a job wrote besides its GLB, as its records list them: the
    files of its old ``transfer.json``, the BVHs of the clips of its old options record (``rig``)."""
    try:
        if isinstance(settings, RigSettings):
            from zptlib.pipeline.outputs import rig_paths

            old = recorded_options(job, settings) or {}
            bvh = bool((old.get("options") or {}).get("bvh"))
            return rig_paths(job.out, [str(c) for c in old.get("clips") or []], bvh)[1:]
        files = json.loads((job.out / "transfer.json").read_text())["files"]
        # Only names inside the job's directory: a record never makes a job delete elsewhere.
        return [job.out / n for n in files if isinstance(n, str) and n == Path(n).name]
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return []


def _commit(staging: Path, dest: Path, last: str, stale: Path | None = None, obsolete=()) -> list[Path]:
    """Rename every file of ``staging`` into ``dest``, ``last`` (the completion record) after the
    others and its old copy removed first, and first of all ``stale`` (the old options record: it
    must never describe the new files); then remove the ``obsolete`` files the new ones do not
    replace (an earlier run's extra frames); ``staging`` is removed."""
    if stale is not None:
        stale.unlink(missing_ok=True)
    dest.mkdir(parents=True, exist_ok=True)
    (dest / last).unlink(missing_ok=True)
    names = sorted(p.name for p in staging.iterdir() if p.name != last) + [last]
    for n in names:
        os.replace(staging / n, dest / n)
    staging.rmdir()
    written = [dest / n for n in names]
    for p in set(obsolete) - set(written):
        p.unlink(missing_ok=True)
    return written


# --------------------------------------------------------------------------------------------------
# Running a job
# --------------------------------------------------------------------------------------------------


def _resolved(cache: dict, key, pose, frames, models, config: TransferConfig) -> SourcePose:
    from zptlib.pipeline.transfer import resolve_pose

    key = (key, models.skeleton, repr(frames), config.pose_iterations, config.seed)
    if key not in cache:
        if isinstance(pose, tuple):  # a --motion-from clip: (source file, clip), read onto the skeleton
            from zptlib.io.rig_motion import rig_joints

            pose = rig_joints(*pose, skeleton=models.skeleton)
        cache[key] = resolve_pose(
            pose, frames=frames, prior=models.prior, iterations=config.pose_iterations, seed=config.seed
        )
    return cache[key]


def _run_transfer(job: Job, s: TransferSettings, staging: Path, cache: dict, lock) -> list[Path]:
    from zptlib.pipeline.outputs import TransferFiles, transfer_files
    from zptlib.pipeline.transfer import detect_skeleton, load_models

    clip = job.clips[0]
    cfg = s.config
    if cfg.skeleton == "auto":
        cfg = replace(cfg, skeleton=detect_skeleton(job.target))
    models = load_models(s.pose_checkpoint, cfg.method, cfg.skeleton)
    src = _resolved(cache, clip, dict(s.poses)[clip], s.frames, models, cfg)
    files = TransferFiles(s.fmt, s.write_frames, s.preview, s.fps)
    transfer_files(job.target, staging, src, clip, config=cfg, models=models, files=files, progress=False,
                   prepare_lock=lock)  # fmt: skip
    return _commit(staging, job.out, "transfer.json", options_path(job, s), _previous_outputs(job, s))


def _run_rig(job: Job, s: RigSettings, staging: Path, cache: dict, lock) -> list[Path]:
    from zptlib.pipeline.outputs import rig_files
    from zptlib.pipeline.transfer import load_models

    models = load_models()
    sources = [(n, _resolved(cache, n, p, s.frames, models, s.config)) for n, p in s.sources]
    rig_files(job.target, staging / job.out.name, sources, config=s.config, frames=s.frames, bvh=s.bvh,
              progress=False, prepare_lock=lock)  # fmt: skip
    return _commit(staging, job.out.parent, job.out.name, options_path(job, s), _previous_outputs(job, s))


def execute(job: Job, settings, *, cache: dict | None = None, lock=None) -> JobResult:
    """Run one job (``settings``: :class:`TransferSettings` or :class:`RigSettings`), write its outputs
    atomically (:func:`staging_dir`) and then its options record (:func:`options_path`); never
    raises but ``KeyboardInterrupt``.

    Parameters
    ----------
    job : the :class:`Job`.
    settings : what the batch's jobs share.
    cache : resolved clips kept between jobs (a worker's).
    lock : a context manager held while the character is prepared.

    Returns
    -------
    :class:`JobResult`: ``done``, ``refused`` (:data:`USER_ERRORS`: the message is the kit's) or
    ``failed`` (the exception and its traceback).
    """
    t0 = time.perf_counter()
    staging = staging_dir(job)
    cache = {} if cache is None else cache
    try:
        shutil.rmtree(staging, ignore_errors=True)  # a killed run's leftovers
        if isinstance(settings, RigSettings):
            outputs = _run_rig(job, settings, staging, cache, lock)
        else:
            outputs = _run_transfer(job, settings, staging, cache, lock)
        _write_options(job, settings)  # last: a record only ever describes outputs all in place
        notes = _notes(job, settings)
        return JobResult(job, "done", notes, time.perf_counter() - t0, tuple(outputs))
    except USER_ERRORS as e:
        return JobResult(job, "refused", _one_line(str(e)), time.perf_counter() - t0)
    except Exception as e:  # a bug: reported, and the batch goes on
        return JobResult(job, "failed", _one_line(f"{type(e).__name__}: {e}"), time.perf_counter() - t0,
                         detail=traceback.format_exc())  # fmt: skip
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _notes(job: Job, settings) -> str:
    """A done job's message: the notes of its ``transfer.json`` (transfer), its clip count (rig)."""
    if isinstance(settings, RigSettings):
        return f"{len(job.clips)} clips"
    try:
        record = json.loads((job.out / "transfer.json").read_text())
        return _one_line(f"{record['frames']} frames; " + "; ".join(record.get("notes", [])))
    except (OSError, ValueError, KeyError):
        return ""


# Worker processes: the settings, the locks and the resolved clips of this process.
_WORKER: dict = {}


def _init_worker(settings, locks) -> None:
    """A worker's initializer: one torch thread (the workers share the cores), the modules loaded."""
    import torch

    torch.set_num_threads(1)
    _WORKER.update(settings=settings, locks=locks, cache={})
    try:
        from zptlib.pipeline.transfer import load_models

        if isinstance(settings, RigSettings):
            load_models()
        else:
            sk = settings.config.skeleton if settings.config.skeleton != "auto" else "human"
            load_models(settings.pose_checkpoint, settings.config.method, sk)
    except Exception:  # a job will report it (an initializer that raises would be restarted forever)
        pass


def _lock_of(job: Job, locks):
    return locks[zlib.crc32(str(job.target.resolve()).encode()) % len(locks)]


def _run_in_worker(job: Job) -> JobResult:
    return execute(job, _WORKER["settings"], cache=_WORKER["cache"], lock=_lock_of(job, _WORKER["locks"]))


def run_batch(jobs, settings, *, workers: int = 1, force: bool = False, progress: bool = True) -> BatchResult:
    """Run a batch's jobs: the complete ones made with these options skipped (unless ``force``),
    the others by :func:`execute`, in this process (``workers=1``) or in ``workers`` ``spawn``
    processes. A done job that replaced outputs of other options (or of unrecorded ones) has
    :attr:`JobResult.redone` set and its message starts with the options that changed.

    Parameters
    ----------
    jobs : the :class:`Job` list (:func:`transfer_jobs`, :func:`rig_jobs`).
    settings : :class:`TransferSettings` or :class:`RigSettings`.
    workers : processes (at most one per job to run).
    force : redo complete jobs too.
    progress : one progress bar over the jobs.

    Returns
    -------
    :class:`BatchResult`, its results in the order of ``jobs``.
    """
    import multiprocessing

    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    jobs = list(jobs)
    results: dict[Job, JobResult] = {}
    todo = []
    redo: dict[Job, tuple[str, list[str]]] = {}
    for job in jobs:
        skip, why, changed = (False, "", []) if force else _resume(job, settings)
        if skip:
            results[job] = JobResult(
                job, "skipped", "outputs complete (--force redoes it)", 0.0, _outputs_of(job, settings)
            )
        else:
            todo.append(job)
            if why:
                redo[job] = (why, changed)
    # Clip by clip, so workers starting together take different characters (each fits its shape once).
    order = {c: i for i, c in enumerate(dict.fromkeys(c for j in jobs for c in j.clips[:1]))}
    todo.sort(key=lambda j: order.get(j.clips[0], 0) if j.clips else 0)
    bar = tqdm(total=len(jobs), initial=len(results), desc="batch", unit="job", disable=not progress)
    try:
        n = min(workers, len(todo))
        if n <= 1:
            cache: dict = {}
            for job in todo:
                results[job] = execute(job, settings, cache=cache)
                bar.update()
        else:
            ctx = multiprocessing.get_context("spawn")
            locks = [ctx.Lock() for _ in range(_LOCKS)]
            with ctx.Pool(n, initializer=_init_worker, initargs=(settings, locks)) as pool:
                for r in pool.imap_unordered(_run_in_worker, todo):
                    results[r.job] = r
                    bar.update()
                pool.close()  # the workers exit on their own (leaving the block terminates them)
                pool.join()
    finally:
        bar.close()
    for job, (why, changed) in redo.items():
        r = results.get(job)
        if r is not None and r.status == "done":
            message = f"changed: {', '.join(changed)}; {r.message}" if changed else r.message
            results[job] = replace(r, redone=why, message=message)
    return BatchResult([results[j] for j in jobs if j in results], time.perf_counter() - t0)


# --------------------------------------------------------------------------------------------------
# The summary
# --------------------------------------------------------------------------------------------------


def _outputs_cell(outputs, out: Path) -> str:
    """The outputs relative to ``out``, ``;``-separated, a job's per-frame meshes as one
    ``frame_*.<fmt> (N)`` entry."""
    cells: list[str] = []
    frames: dict[str, int] = {}
    for p in outputs:
        p = Path(p)
        try:
            rel = p.relative_to(out).as_posix()
        except ValueError:
            rel = p.as_posix()
        if p.stem.startswith("frame_") and p.stem[6:].isdigit():
            key = rel.rsplit("/", 1)[0] + f"/frame_*{p.suffix}" if "/" in rel else f"frame_*{p.suffix}"
            if key not in frames:
                cells.append(key)
            frames[key] = frames.get(key, 0) + 1
        else:
            cells.append(rel)
    return ";".join(f"{c} ({frames[c]})" if c in frames else c for c in cells)


def write_summary(path, results, out=None) -> Path:
    """Write ``summary.csv`` (:data:`SUMMARY_COLUMNS`, one row per result; a ``rig`` job's clips
    ``;``-separated; a redone job's status ``redone: <why>``; outputs relative to ``out``), atomically."""
    path = Path(path)
    out = Path(out) if out is not None else path.parent
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.partial")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(SUMMARY_COLUMNS)
        for r in results:
            status = f"redone: {r.redone}" if r.redone else r.status
            w.writerow([str(r.job.target), ";".join(r.job.clips), status, r.message, f"{r.seconds:.2f}",
                        _outputs_cell(r.outputs, out)])  # fmt: skip
    os.replace(tmp, path)
    return path


def write_error_log(path, results) -> Path | None:
    """Write the tracebacks of the failed jobs to ``path`` (None, and an old log removed, when none failed)."""
    path = Path(path)
    failed = [r for r in results if r.status == "failed"]
    if not failed:
        path.unlink(missing_ok=True)
        return None
    text = "\n".join(f"== {r.job.target} ({';'.join(r.job.clips)})\n{r.detail}" for r in failed)
    path.write_text(text)
    return path
