"""The kit's body model: Anny bodies as :class:`~zptlib.core.character.Character`s, the one place that
talks to Anny (as ``smplx`` keeps its body models), and the average human, built once per process.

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
import io
import os
import sys
import tempfile

import numpy as np
import torch

from zptlib.core import frame, skeleton
from zptlib.core.character import Character
from zptlib.core.pose import pose_character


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


@functools.lru_cache(maxsize=1)
def _average_human() -> Character:
    ph = {k: np.array([0.5]) for k in ("gender", "muscle", "weight", "proportions")}
    ph["age"] = np.array([2 / 3])
    ph["height"] = np.array([0.375])
    return anny_characters(ph, names=["average-human"])[0]


def average_human() -> Character:
    """The fixed average Anny human: the source avatar, the paper's "marker man", and the
    reference body of the nearest-point baselines.

    Phenotypes at 0.5 except age 2/3 (Anny's "young" adult anchor) and height 0.375, which give
    an adult of about 1.7 m. Built once per process; each call returns a copy, so a caller that
    edits its arrays never changes anyone else's."""
    c = _average_human()
    return Character(
        c.vertices.copy(), c.faces.copy(), c.weights.copy(), c.joints.copy(), c.name, dict(c.meta)
    )
