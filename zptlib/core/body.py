"""The kit's body model: Anny bodies as :class:`~zptlib.core.character.Character`s, the one place that
talks to Anny (as ``smplx`` keeps its body models), and the average human, built once per machine
(cached on disk, :func:`average_human_cache_path`) and read once per process.

Conversion steps, all here so no other module knows Anny's conventions:

1. Anny's rest mesh (an A-pose), its bone heads and its sparse skinning weights over 104 bones;
2. weights summed onto the 21 posed joints of :mod:`zptlib.core.skeleton` (fingers and toes rigid);
3. native frame (Z up, facing -Y) to the canonical frame (Y up, facing +Z), see :mod:`zptlib.core.frame`;
4. A-pose to T-pose: the upper and lower arms are turned about their joints until the arm points
   along +-X, by the kit's own LBS, and the posed mesh becomes the rest mesh;
5. feet on y = 0, pelvis on the Y axis.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.metadata
import io
import json
import logging
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

from zptlib.core import frame, skeleton
from zptlib.core.character import Character
from zptlib.core.pose import pose_character

_log = logging.getLogger(__name__)

#: Version of the on-disk body cache's layout (:func:`average_human_cache_path`); bump it when what
#: a cache file holds changes, so old files are ignored rather than misread.
CACHE_FORMAT = 1

#: The average human's phenotypes (:func:`average_human`), in the order Anny is given them.
AVERAGE_HUMAN_PHENOTYPES = {"gender": 0.5, "muscle": 0.5, "weight": 0.5, "proportions": 0.5, "age": 2 / 3,
                            "height": 0.375}  # fmt: skip

# The kit's modules whose code turns Anny's output into the average human: their source is part of
# the cache key, so an edit to the conversion (frame, T-pose, LBS ...) rebuilds the cached body
# instead of serving one the current code would not make.
_BUILD_MODULES = ("body", "character", "frame", "lbs", "mesh", "pose", "skeleton")


@contextlib.contextmanager
def _silenced():
    """Silence Python-level and file-descriptor-level stdout/stderr inside the block.

    Anny imports NVIDIA warp, whose native code prints "Warp CUDA warning: Could not find or load
    the NVIDIA CUDA driver" straight to file descriptor 2 on a machine without a GPU; Jupyter
    forwards that descriptor into every notebook as a red block, so ``redirect_stderr`` alone is
    not enough. What was printed is kept and shown only if the block raises."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    with tempfile.TemporaryFile(mode="w+b") as sink:
        try:
            os.dup2(sink.fileno(), 1)
            os.dup2(sink.fileno(), 2)
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
                yield
        except BaseException:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            sink.seek(0)
            sys.stderr.write(sink.read().decode(errors="replace"))
            raise
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)


@functools.lru_cache(maxsize=2)
def anny_model(local_changes: bool = False):
    """The Anny model (built once per process; the first build ever takes about a minute).

    Parameters
    ----------
    local_changes : expose Anny's 256 local shape changes with phenotype extrapolation
        (used by the stylized characters); plain humans do not need them.
    """
    # Anny imports NVIDIA warp, which prints a banner about the missing CUDA driver; keep it
    # out of notebooks and logs.
    os.environ.setdefault("WARP_LOG_LEVEL", "error")
    with _silenced():
        import anny

        if local_changes:
            model = anny.Anny(local_changes="all", extrapolate_phenotypes=True)
        else:
            model = anny.Anny()
        model.eval()
        with torch.no_grad():
            model()  # the first forward loads warp's skinning kernel, which prints a line too
    return model


@functools.lru_cache(maxsize=2)
def _bone_maps(local_changes: bool):
    model = anny_model(local_changes)
    labels = list(model.bone_labels)
    bone_to_joint = skeleton.HUMAN.bone_to_joint(labels)
    head_bone = np.array([labels.index(skeleton.HUMAN.bone_map[n][0]) for n in skeleton.HUMAN.joint_names])
    faces = model.get_triangular_faces().cpu().numpy().astype(np.int64)
    idx = model.vertex_bone_indices.cpu().numpy()
    w = model.vertex_bone_weights.cpu().numpy().astype(np.float64)
    V = idx.shape[0]
    joint_w = np.zeros((V, skeleton.HUMAN.num_joints), dtype=np.float64)
    np.add.at(joint_w, (np.repeat(np.arange(V), idx.shape[1]), bone_to_joint[idx].ravel()), w.ravel())
    joint_w /= joint_w.sum(axis=1, keepdims=True)
    return faces, joint_w.astype(np.float32), head_bone


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Axis-angle (3,) of the shortest rotation taking direction ``a`` to direction ``b``."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.dot(a, b))
    if s < 1e-9:
        return np.zeros(3)
    return axis / s * np.arctan2(s, c)


def _t_pose(vertices: np.ndarray, faces, weights, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Turn the arms of an A-pose body to a T-pose; returns new (vertices, joints)."""
    J = skeleton.HUMAN.joint_index
    pose = np.zeros((skeleton.HUMAN.num_joints, 3))
    for side, sign in (("L", 1.0), ("R", -1.0)):
        target = np.array([sign, 0.0, 0.0])
        ua, la, wr = J(f"upperarm.{side}"), J(f"lowerarm.{side}"), J(f"wrist.{side}")
        # Upper arm: point the shoulder->elbow segment along +-X.
        r_ua = _rotation_between(joints[la] - joints[ua], target)
        pose[ua] = r_ua
        # Lower arm: straighten elbow->wrist along +-X too (rotation local to the upper arm,
        # whose rest orientation is the identity, so undo the parent's rotation first).
        from scipy.spatial.transform import Rotation

        R_ua = Rotation.from_rotvec(r_ua)
        forearm_after_ua = R_ua.apply(joints[wr] - joints[la])
        pose[la] = (
            R_ua.inv() * Rotation.from_rotvec(_rotation_between(forearm_after_ua, target)) * R_ua
        ).as_rotvec()
    tmp = Character(vertices, faces, weights, joints, name="a-pose")
    posed = pose_character(tmp, pose[None].astype(np.float32))
    return posed.vertices[0].numpy(), posed.joints[0].numpy()


def anny_characters(
    phenotypes: dict[str, np.ndarray],
    local_changes: dict[str, np.ndarray] | None = None,
    names: list[str] | None = None,
    batch_size: int = 16,
) -> list[Character]:
    """Build Anny bodies in the canonical frame and T-pose.

    Parameters
    ----------
    phenotypes : phenotype name -> (N,) values in [0, 1] (Anny's ``gender``, ``age``,
        ``muscle``, ``weight``, ``height``, ``proportions``); missing ones default to 0.5.
    local_changes : optional local-change name -> (N,) values (needs the local-change model).
    names : optional character names.
    batch_size : bodies per Anny forward pass.

    Returns
    -------
    list of N Characters (vertices float32, 13,718 vertices each, 21-joint weights).
    """
    use_lc = bool(local_changes)
    model = anny_model(use_lc)
    faces, weights, head_bone = _bone_maps(use_lc)
    n = len(next(iter(phenotypes.values())))
    names = names or [f"anny-{i:04d}" for i in range(n)]
    out = []
    for s in range(0, n, batch_size):
        sl = slice(s, min(n, s + batch_size))
        kw = {k: torch.as_tensor(np.asarray(v)[sl], dtype=torch.float64) for k, v in phenotypes.items()}
        lc = None
        if use_lc:
            lc = {
                k: torch.as_tensor(np.asarray(v)[sl], dtype=torch.float64) for k, v in local_changes.items()
            }
        with torch.no_grad():
            res = model(phenotype_kwargs=kw, local_changes_kwargs=lc)
        verts = res["rest_vertices"].cpu().numpy()
        heads = res["rest_bone_heads"].cpu().numpy()
        for b in range(verts.shape[0]):
            i = s + b
            v = frame.anny_to_canonical(verts[b])
            j = frame.anny_to_canonical(heads[b][head_bone])
            v, j = _t_pose(v.astype(np.float32), faces, weights, j.astype(np.float32))
            off = frame.ground_offset(v, j[0])
            meta = {
                "source": "anny",
                "phenotype": {k: float(np.asarray(p)[i]) for k, p in phenotypes.items()},
            }
            if use_lc:
                meta["local_changes"] = {k: float(np.asarray(p)[i]) for k, p in local_changes.items()}
            out.append(Character(v + off, faces, weights, j + off, name=names[i], meta=meta))
    return out


def cache_dir() -> Path:
    """The kit's cache directory: ``$ZPT_CACHE_DIR``, else ``$ZPT_CACHE`` (the shape-code cache's
    variable, so one setting moves both), else ``$XDG_CACHE_HOME/zpt-kit``, else ``~/.cache/zpt-kit``.
    Nothing is created here."""
    for var in ("ZPT_CACHE_DIR", "ZPT_CACHE"):
        if os.environ.get(var):
            return Path(os.environ[var])
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "zpt-kit"


def _package_version(name: str) -> str:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def _cache_key(what: str, params: dict) -> str:
    """Hash of everything a cached body depends on: the cache format, the body model's version (and
    torch's and numpy's, which compute it), the build parameters and the kit's conversion code."""
    here = Path(__file__).resolve().parent
    code = hashlib.sha256()
    for m in _BUILD_MODULES:
        code.update((here / f"{m}.py").read_bytes())
    spec = {"format": CACHE_FORMAT, "what": what, "params": params, "code": code.hexdigest(),
            "versions": {p: _package_version(p) for p in ("anny", "torch", "numpy")}}  # fmt: skip
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:24]


def average_human_cache_path() -> Path:
    """The file the average human is cached in: ``cache_dir()/bodies/average_human-<key>.npz``, the key
    hashing Anny's version, :data:`AVERAGE_HUMAN_PHENOTYPES`, :data:`CACHE_FORMAT` and the conversion
    code (a changed key is a new file: the body is rebuilt)."""
    key = _cache_key("average_human", AVERAGE_HUMAN_PHENOTYPES)
    return cache_dir() / "bodies" / f"average_human-{key}.npz"


def _read_cached(path: Path) -> Character | None:
    """The character cached at ``path``, or None when there is none or it cannot be trusted."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["key"]) != path.stem:  # a file renamed or copied by hand: its key is not this one
                raise ValueError(f"its key {str(z['key'])!r} is not the file's")
            return Character(z["vertices"], z["faces"], z["weights"], z["joints"], str(z["name"]),
                             json.loads(str(z["meta"])), skeleton.get(str(z["skeleton"])))  # fmt: skip
    except Exception as e:  # corrupt, truncated or foreign: rebuild, never crash
        _log.warning("zpt-kit: rebuilding the unreadable body cache %s (%s: %s)", path, type(e).__name__, e)
        return None


def _write_cached(path: Path, character: Character) -> None:
    """Write ``character`` to ``path`` atomically (a temporary file, then ``os.replace``: a reader never
    sees half a file, two writers never mix); an unwritable cache only costs the next process a build."""
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            # Uncompressed: the arrays are stored exactly and read in milliseconds.
            np.savez(f, key=np.array(path.stem), vertices=character.vertices, faces=character.faces,
                     weights=character.weights, joints=character.joints, name=np.array(character.name),
                     meta=np.array(json.dumps(character.meta)), skeleton=np.array(character.skeleton.name))  # fmt: skip
        os.chmod(tmp, 0o644)  # mkstemp makes it private; the cache is no secret, others may share it
        os.replace(tmp, path)
    except OSError as e:
        _log.warning("zpt-kit: cannot write the body cache %s (%s); it is rebuilt next time", path, e)
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def _build_average_human() -> Character:
    ph = {k: np.array([v]) for k, v in AVERAGE_HUMAN_PHENOTYPES.items()}
    return anny_characters(ph, names=["average-human"])[0]


@functools.lru_cache(maxsize=1)
def _average_human() -> Character:
    # The disk cache saves each process the Anny build (seconds); the lru_cache saves each call the read.
    path = average_human_cache_path()
    c = _read_cached(path)
    if c is None:
        c = _build_average_human()
        _write_cached(path, c)
    return c


def average_human() -> Character:
    """The fixed average Anny human: the source avatar, the paper's "marker man", and the
    reference body of the nearest-point baselines.

    Phenotypes at 0.5 except age 2/3 (Anny's "young" adult anchor) and height 0.375, which give
    an adult of about 1.7 m. Built once and cached on disk (:func:`average_human_cache_path`; the
    cached arrays are the built ones, bit for bit), read once per process; each call returns a copy,
    so a caller that edits its arrays never changes anyone else's."""
    c = _average_human()
    return Character(
        c.vertices.copy(), c.faces.copy(), c.weights.copy(), c.joints.copy(), c.name, dict(c.meta)
    )
