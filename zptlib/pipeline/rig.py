"""A rig out of the pose module: our skeleton and per-vertex skinning weights for any character.

The committed pose module is *kinematic* (:mod:`zptlib.models.pose_deform`): it poses a character by
linear blend skinning of its joints' rigid transforms, the joints read from its blend weights
``w(x, s)`` by a regressor and the rotations those of the source. So its blend weights over our joints
and the rest joints it estimates are a rig; :func:`rig` reads them off a prepared character, keeps
each vertex's strongest influences (:attr:`RigConfig.influences`, renormalised) and expresses the
skeleton in the user's frame and units: every joint's rest orientation is the identity there, a clip's
local rotations are the source's conjugated by the file's frame, and the root carries the root motion.

:func:`rig_clip` turns a pose source into such a clip, :func:`pose_rig` poses the rig with it (the
maths a skinned glTF encodes), and :func:`zptlib.io.skinned_gltf.write_skinned_glb` writes both as a
skinned, animated glTF any engine plays (:func:`write_rigged`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from zptlib.core.skeleton import Skeleton
from zptlib.core.skeleton import get as get_skeleton
from zptlib.pipeline.config import PreparedCharacter, SourcePose, TransferConfig
from zptlib.pipeline.loading import Models
from zptlib.pipeline.skeletons import load_models, plan, prepare_character, resolve_pose

__all__ = [
    "RigConfig",
    "CharacterRig",
    "rig",
    "rig_clip",
    "pose_rig",
    "posed_result",
    "write_rigged",
    "top_influences",
]


@dataclass(frozen=True)
class RigConfig:
    """Settings of :func:`rig`.

    Attributes
    ----------
    influences : joints kept per vertex (glTF's ``JOINTS_0`` holds 4; engines commonly skin with 4).
    deform_chunk : vertices per chunk when reading the blend weights.
    ttt_frames : adapt the module to the character by test-time training on up to this many frames of
        the pose sources given to :func:`rig` (``adapt_to``; evenly spread over them) before reading the
        weights and joints (0: the zero-shot module). One rig serves every clip, so one adaptation;
        on real-val it lowered the rig's PMD on 9 of 9 humanoids (12.95 -> 12.80 cm on average).
    """

    influences: int = 4
    deform_chunk: int = 2048
    ttt_frames: int = 64

    def __post_init__(self):
        if not 1 <= self.influences <= 4:
            raise ValueError(f"influences must be 1 to 4 (one JOINTS_0 set), got {self.influences}")
        if self.deform_chunk < 1:
            raise ValueError(f"deform_chunk must be >= 1, got {self.deform_chunk}")
        if self.ttt_frames < 0:
            raise ValueError(f"ttt_frames must be >= 0, got {self.ttt_frames}")


@dataclass
class CharacterRig:
    """A character with our skeleton and skinning weights.

    Attributes
    ----------
    character : the :class:`PreparedCharacter` it was read off.
    skeleton : the :class:`~zptlib.core.skeleton.Skeleton` (joint names and parents).
    canonical_joints : (J, 3) float32 rest joints in the canonical frame (metres).
    joints : (J, 3) float64 rest joints in the user's frame and units.
    weights : (V, J) float32 the pose module's blend weights at every vertex (rows sum to 1).
    skin_joints : (V, k) int64 the ``k`` strongest joints of every vertex, strongest first.
    skin_weights : (V, k) float32 their weights, renormalised to sum to 1.
    models : the :class:`Models` it came from.
    """

    character: PreparedCharacter = field(repr=False)
    skeleton: Skeleton = field(repr=False)
    canonical_joints: np.ndarray = field(repr=False)
    joints: np.ndarray = field(repr=False)
    weights: np.ndarray = field(repr=False)
    skin_joints: np.ndarray = field(repr=False)
    skin_weights: np.ndarray = field(repr=False)
    models: Models = field(repr=False)

    @property
    def num_joints(self) -> int:
        return len(self.skeleton.joint_names)

    def skinned_mesh(self, name: str = "character"):
        """The rig as a :class:`zptlib.io.skinned_gltf.SkinnedMesh` in the user's frame and units."""
        from zptlib.io.skinned_gltf import SkinnedMesh

        k = self.skin_joints.shape[1]
        idx = np.zeros((len(self.skin_joints), 4), np.int64)
        wts = np.zeros((len(self.skin_weights), 4), np.float32)
        idx[:, :k], wts[:, :k] = self.skin_joints, self.skin_weights
        return SkinnedMesh(
            vertices=np.asarray(self.character.vertices, np.float64), faces=np.asarray(self.character.faces),
            joint_names=tuple(self.skeleton.joint_names), parents=np.asarray(self.skeleton.parents),
            rest_joints=self.joints, skin_joints=idx, skin_weights=wts, name=name,
        )  # fmt: skip


def top_influences(weights: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` largest weights of every row, strongest first, renormalised to sum to 1.

    Parameters
    ----------
    weights : (V, J) float non-negative weights.
    k : influences kept, 1 <= k <= J.

    Returns
    -------
    ``(joints (V, k) int64, weights (V, k) float32)``; a row whose kept weights are all 0 gives its
    whole weight to its first joint.
    """
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim != 2 or not 1 <= k <= w.shape[1]:
        raise ValueError(f"weights must be (V, J) with 1 <= k <= J, got {w.shape} and k={k}")
    idx = np.argsort(-w, axis=1, kind="stable")[:, :k]
    top = np.take_along_axis(w, idx, axis=1)
    total = top.sum(1, keepdims=True)
    top = np.where(total > 0, top / np.where(total > 0, total, 1.0), np.eye(1, k))
    return idx.astype(np.int64), top.astype(np.float32)


def rig(target, *, config: TransferConfig = TransferConfig(rest_pose="as-is"), models: Models | None = None,
        rig_config: RigConfig = RigConfig(), adapt_to=()) -> CharacterRig:  # fmt: skip
    """Rig a character: our skeleton at the rest joints the pose module estimates, and its blend
    weights as skinning weights.

    Parameters
    ----------
    target : a mesh path, mesh object or ``(vertices, faces)`` (prepared here, see
        :func:`~zptlib.pipeline.skeletons.prepare_character`), or a :class:`PreparedCharacter`.
    config : :class:`TransferConfig` of the preparation. The rig binds the file's own rest, so the
        default keeps it as it is (``rest_pose="as-is"``: an A-pose stays the bind pose).
    models : :func:`~zptlib.pipeline.skeletons.load_models` (default: the committed modules of
        ``config.skeleton``).
    rig_config : :class:`RigConfig`.
    adapt_to : resolved :class:`SourcePose` values whose frames test-time training adapts the module
        to (``rig_config.ttt_frames > 0``; ``config.ttt_config`` its settings).

    Returns
    -------
    :class:`CharacterRig`.

    Raises
    ------
    ValueError
        Any of :func:`prepare_character`'s, a pose module that does not pose by joints (only a
        ``kinematic`` module has a skeleton to export), or a character prepared with its arms raised
        from its rest (its canonical mesh is then not the file's rest).
    """
    from zptlib.models.deform_mesh import blend_weights, rest_joints
    from zptlib.models.fitted_character import FittedCharacter

    if models is None:
        sk = config.skeleton if config.skeleton != "auto" else None
        if isinstance(target, PreparedCharacter):
            sk = target.skeleton
        models = load_models(skeleton=sk) if sk else None
    character = (
        target
        if isinstance(target, PreparedCharacter)
        else prepare_character(target, config=config, models=models)
    )
    if models is None:
        models = load_models(skeleton=character.skeleton)
    model = models.pose_model
    if not model.config.kinematic:
        raise ValueError(
            f"the {models.skeleton} pose module moves its parts by learned transforms, not by joints: it has no "
            "skeleton to export (only a kinematic module, like the committed human one, gives a rig)"
        )
    if character.arm_lift is not None:
        raise ValueError(
            "the character was prepared with its arms raised from its rest (rest_pose='auto' on an A-pose): "
            "prepare it with TransferConfig(rest_pose='as-is') so the rig binds the file's own rest"
        )
    fit = character.shape_fit
    mesh = FittedCharacter(
        character.canonical, character.faces, fit.code, local=fit.local, height=character.height
    )
    chunk = rig_config.deform_chunk
    if rig_config.ttt_frames and adapt_to:
        model = _adapted(model, models, character, list(adapt_to), rig_config.ttt_frames, config)
    w = blend_weights(model, mesh, shape_model=models.shape_model, chunk=chunk)
    J = rest_joints(model, mesh, shape_model=models.shape_model, chunk=chunk)
    idx, wts = top_influences(w, rig_config.influences)
    return CharacterRig(
        character=character, skeleton=get_skeleton(models.skeleton), canonical_joints=J,
        joints=character.normalisation.invert(J), weights=w, skin_joints=idx, skin_weights=wts, models=models,
    )  # fmt: skip


def _adapted(
    model, models: Models, character: PreparedCharacter, sources: list, frames: int, config: TransferConfig
):
    """A copy of ``model`` adapted to the character by test-time training on up to ``frames`` frames of
    ``sources``, driven by the source avatar in the same poses (as :func:`~zptlib.pipeline.transfer.transfer`
    drives it)."""
    from zptlib.fitting.ttt import DrivingPair, adapt
    from zptlib.models.fitted_character import FittedCharacter
    from zptlib.pipeline.character import driving_fit
    from zptlib.pipeline.loading import source_avatar

    codes = np.concatenate([np.asarray(s.codes, np.float32) for s in sources])
    poses = np.concatenate([np.asarray(s.poses, np.float32) for s in sources])
    posed = np.concatenate([np.asarray(s.avatar_posed, np.float32) for s in sources])
    pick = np.unique(np.linspace(0, len(codes) - 1, min(frames, len(codes))).round().astype(int))
    fit = character.shape_fit
    fitted = FittedCharacter(character.fit_vertices, character.fit_faces, fit.code, character.fit_parts,
                             local=fit.local, height=character.height)  # fmt: skip
    # The same fit transfer() drives with, read from the disk cache when a process made it before.
    a, d = source_avatar(models), driving_fit(models, config.seed, config.cache)
    drive = DrivingPair(a.vertices, posed[pick], d.code, d.local)
    rot = poses[pick] if config.source_rotations else None
    return adapt(model, fitted, codes[pick], drive, config=config.ttt_config, shape_model=models.shape_model,
                 poses=rot).model  # fmt: skip


def _local_rotmats(poses: np.ndarray) -> np.ndarray:
    from zptlib.core import lbs

    with torch.no_grad():
        aa = torch.as_tensor(np.asarray(poses, np.float32))
        return lbs.axis_angle_to_matrix(aa.reshape(-1, 3)).reshape(*aa.shape[:2], 3, 3).double().numpy()


def pose_rig(rig_: CharacterRig, rotations: np.ndarray, root_translation: np.ndarray | None = None,
             *, canonical: bool = True) -> np.ndarray:  # fmt: skip
    """Pose the rig by linear blend skinning with its kept influences.

    Parameters
    ----------
    rig_ : the :class:`CharacterRig`.
    rotations : (T, J, 3) float local axis-angle rotations in the canonical frame (a
        :class:`SourcePose`'s ``poses``), or (T, J, 3, 3) rotation matrices.
    root_translation : (T, 3) float canonical metres added to every vertex, or None.
    canonical : return canonical vertices (else the user's frame and units).

    Returns
    -------
    (T, V, 3) float32 posed vertices.
    """
    from zptlib.core import lbs
    from zptlib.models.part_transforms import kinematic_transforms

    R = np.asarray(rotations, dtype=np.float64)
    R = _local_rotmats(R) if R.shape[-1] == 3 and R.ndim == 3 else R
    T = len(R)
    with torch.no_grad():
        rot = torch.as_tensor(R, dtype=torch.float32)
        J = torch.as_tensor(rig_.canonical_joints, dtype=torch.float32)
        glob = lbs.joint_chain(rot, J, rig_.skeleton.parents)[1]
        A = kinematic_transforms(J.expand(T, -1, -1), glob, rig_.skeleton.parents).matrix  # (T, J, 3, 4)
        x = torch.as_tensor(rig_.character.canonical, dtype=torch.float32)
        w = torch.zeros(len(x), rig_.num_joints)
        w.scatter_(1, torch.as_tensor(rig_.skin_joints), torch.as_tensor(rig_.skin_weights))
        out = lbs.blend(x.expand(T, -1, -1), w.expand(T, -1, -1), A).numpy()
    if root_translation is not None:
        out = out + np.asarray(root_translation, np.float32)[:, None, :]
    return (
        out.astype(np.float32) if canonical else rig_.character.normalisation.invert(out).astype(np.float32)
    )


def rig_clip(
    rig_: CharacterRig, pose, *, name: str = "clip", frames=None, config: TransferConfig = TransferConfig()
):
    """A pose source as a clip of the rig: local joint rotations in the user's frame and the root's
    translation from its rest position.

    Parameters
    ----------
    rig_ : the :class:`CharacterRig`.
    pose : any pose source :func:`~zptlib.pipeline.skeletons.resolve_pose` takes, or a resolved
        :class:`SourcePose`.
    name : the clip's name.
    frames : frames of a clip (indices or a slice; default all).
    config : ``root_motion`` (the source's travel scaled to the character's legs, feet on the floor, as
        :func:`~zptlib.pipeline.transfer.transfer` does; False: the root stays at its rest),
        ``source_rotations`` (the source's own rotations; False: the pose codes' decoding),
        ``pose_iterations`` and ``seed`` of the pose fit.

    Returns
    -------
    :class:`zptlib.io.skinned_gltf.SkeletalClip`.
    """
    from scipy.spatial.transform import Rotation

    from zptlib.io.skinned_gltf import SkeletalClip

    models = rig_.models
    src = pose if isinstance(pose, SourcePose) else resolve_pose(
        pose, frames=frames, prior=models.prior, iterations=config.pose_iterations, seed=config.seed
    )  # fmt: skip
    if config.source_rotations:
        poses = np.asarray(src.poses, np.float64)
    else:
        poses = np.asarray(models.prior.decode(src.codes), np.float64)
    local = _local_rotmats(poses)  # (T, J, 3, 3) canonical
    T = len(local)
    transl = np.zeros((T, 3))
    if config.root_motion:
        posed = pose_rig(rig_, local)
        placed = plan(rig_.skeleton.name).place(posed, src, rig_.character)
        transl = np.asarray(placed[:, 0] - posed[:, 0], np.float64)
    n = rig_.character.normalisation
    # In the file's frame a canonical rotation Q is R^T Q R, and a canonical displacement d is R^T d / s.
    local_user = np.einsum("ji,tkjl,lm->tkim", n.rotation, local, n.rotation)
    quat = Rotation.from_matrix(local_user.reshape(-1, 3, 3)).as_quat().reshape(T, -1, 4)
    return SkeletalClip(name=name, rotations=quat.astype(np.float32),
                        root_translation=((transl / n.scale) @ n.rotation).astype(np.float32), fps=float(src.fps))  # fmt: skip


def write_rigged(path: str | Path, rig_: CharacterRig, clips=(), *, name: str | None = None,
                 overwrite: bool = False) -> Path:  # fmt: skip
    """Write the rig and its clips (:func:`rig_clip`) as a skinned, animated GLB
    (:func:`zptlib.io.skinned_gltf.write_skinned_glb`)."""
    from zptlib.io.skinned_gltf import write_skinned_glb

    mesh = rig_.skinned_mesh(name or Path(path).stem)
    return write_skinned_glb(path, mesh, list(clips), overwrite=overwrite)


def posed_result(rig_: CharacterRig, clip, source: SourcePose):
    """The frames a skinned file of the rig plays, as a :class:`~zptlib.pipeline.config.TransferResult`:
    :func:`zptlib.io.skinned_gltf.pose_skinned` at every frame of ``clip`` (the file's maths, in the
    user's frame), their canonical copy, and the preparation's notes."""
    import time

    from zptlib.io.skinned_gltf import pose_skinned
    from zptlib.pipeline.config import TransferResult

    t = time.perf_counter()
    mesh = rig_.skinned_mesh()
    user = np.stack([pose_skinned(mesh, clip, i) for i in range(len(clip.rotations))]).astype(np.float32)
    canonical = rig_.character.normalisation.apply(user).astype(np.float32)
    seconds = time.perf_counter() - t
    return TransferResult(user, rig_.character.faces, canonical, rig_.character, source,
                          timings={"deform": seconds, "total": seconds}, notes=list(rig_.character.notes))  # fmt: skip
