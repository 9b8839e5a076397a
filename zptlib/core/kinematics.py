"""Rotations from joint positions: the geometric guess of a pose, and the rotations it is built from.

:func:`initial_pose` turns target joint positions (and, given, the posed vertices) into our local
axis-angle rotations on a rest skeleton: per joint the Kabsch rotation of its rest bones onto the
target bones (:func:`kabsch`; the shortest :func:`swing` for one bone), or the rotations of linear
blend skinning recovered from the vertices (exact for LBS targets). The pose fits of
:mod:`zptlib.fitting.pose_fit` start from it, and the BVH writer (:mod:`zptlib.io.bvh`) writes joint positions
as rotations with it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from zptlib.core import lbs
from zptlib.core.body import average_human
from zptlib.core.character import Character
from zptlib.core.skeleton import HUMAN, Skeleton

__all__ = ["initial_pose", "global_rotations", "kabsch", "swing", "resolve_avatar"]


def kabsch(P: np.ndarray, Q: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """Best rotations ``R`` with ``R p ~ q``: P, Q (B, N, 3) centred, optional (N,) weights -> (B, 3, 3)."""
    if w is not None:
        P = P * w[None, :, None]
    H = np.einsum("bni,bnj->bij", P, Q)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("bij,bjk->bik", U, Vt)))
    D = np.zeros_like(H)
    D[:, 0, 0] = D[:, 1, 1] = 1.0
    D[:, 2, 2] = d
    return np.einsum("bji,bjk,bkl->bil", Vt, D, np.transpose(U, (0, 2, 1)))


def initial_pose(
    target_joints: np.ndarray,
    rest_joints: np.ndarray,
    target_vertices=None,
    avatar=None,
    skeleton: Skeleton | None = None,
) -> np.ndarray:
    """A quick geometric guess of the pose from target geometry, used to warm start the fit.

    With a posed mesh of the avatar, the bones' global rotations come from inverting LBS
    (:func:`zptlib.core.lbs.transforms_from_vertices`; exact for LBS targets). With joints only, a bone's
    global rotation is the Kabsch rotation of its children's offsets (for a single child the
    shortest swing from the parent's frame: no twist; leaves keep their parent's rotation), which
    reproduces the target joints exactly.

    Parameters
    ----------
    target_joints : (B, J, 3) posed joint positions.
    rest_joints : (J, 3) rest joint positions of the avatar.
    target_vertices : optional (B, V, 3) posed vertices of ``avatar``.
    avatar : the Character whose posed mesh ``target_vertices`` is.
    skeleton : the rig (default: the avatar's, else the human one; J = its joints).

    Returns
    -------
    (B, J, 3) float32 axis-angle local rotations.
    """
    skel = skeleton or (avatar.skeleton if avatar is not None else HUMAN)
    return lbs.global_to_local(
        global_rotations(target_joints, rest_joints, target_vertices, avatar, skel.parents), skel.parents
    )


def global_rotations(
    target_joints, rest_joints, target_vertices=None, avatar=None, parents=HUMAN.parents
) -> np.ndarray:
    """(B, J, 3, 3) float64 global bone rotations guessed from geometry (see :func:`initial_pose`)."""
    from scipy.spatial.transform import Rotation

    B, J = target_joints.shape[:2]
    if len(parents) != J:
        raise ValueError(f"{J} target joints for a skeleton of {len(parents)} joints")
    if target_vertices is not None:
        return lbs.nearest_rotation(lbs.transforms_from_vertices(target_vertices, avatar)[..., :3])
    Rg = np.tile(np.eye(3), (B, J, 1, 1))
    children = [np.flatnonzero(parents == j) for j in range(J)]
    for j in range(J):
        P = Q = None
        if len(children[j]):
            c = children[j]
            P = np.broadcast_to(rest_joints[c] - rest_joints[j], (B, len(c), 3))
            Q = target_joints[:, c] - target_joints[:, j : j + 1]
            if len(c) == 1:
                # One direction fixes the swing only: the shortest rotation from the direction the
                # parent's rotation gives the bone to the target direction (twist inherited).
                b = Q[:, 0] / np.maximum(np.linalg.norm(Q[:, 0], axis=-1, keepdims=True), 1e-9)
                Rp = Rg[:, parents[j]] if j > 0 else np.tile(np.eye(3), (B, 1, 1))
                a_p = np.einsum("bij,bj->bi", Rp, P[:, 0])
                a_p /= np.linalg.norm(a_p, axis=-1, keepdims=True)
                axis = np.cross(a_p, b)
                s = np.linalg.norm(axis, axis=-1, keepdims=True)
                ang = np.arctan2(s, (a_p * b).sum(-1, keepdims=True))
                rv = axis / np.maximum(s, 1e-12) * ang
                Rg[:, j] = Rotation.from_rotvec(rv).as_matrix() @ Rp
                continue
        if P is not None:
            Rg[:, j] = kabsch(np.asarray(P, dtype=np.float64), np.asarray(Q, dtype=np.float64))
        elif j > 0:
            Rg[:, j] = Rg[:, parents[j]]
    return Rg


def resolve_avatar(avatar, skel: Skeleton, needed: bool):
    """The avatar of a fit: a Character, loaded from a path, or the default of the skeleton."""
    if isinstance(avatar, (str, Path)):
        if not Path(avatar).exists():
            raise FileNotFoundError(
                f"no avatar at {avatar}"
                + (
                    ": write it with the quadruped generator's `--avatar PATH` (docs/quadrupeds.md)"
                    if skel is not HUMAN
                    else ""
                )
            )
        avatar = Character.load(avatar)
    if avatar is None:
        if not needed:
            return None
        if skel is not HUMAN:
            raise ValueError(
                f"a {skel.name} prior has no default avatar: pass avatar= (the Character or its .npz, e.g. "
                "data/average_quadruped.npz, see docs/quadrupeds.md)"
            )
        return average_human()
    if avatar.skeleton.name != skel.name:
        raise ValueError(
            f"the avatar {avatar.name!r} is on the {avatar.skeleton.name!r} skeleton, the prior on {skel.name!r}"
        )
    return avatar


def swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(B, 3, 3) shortest rotations taking unit vectors a (B, 3) onto unit vectors b (B, 3)."""
    from scipy.spatial.transform import Rotation

    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=-1, keepdims=True)
    ang = np.arctan2(s, (a * b).sum(-1, keepdims=True))
    return Rotation.from_rotvec(axis / np.maximum(s, 1e-12) * ang).as_matrix()
