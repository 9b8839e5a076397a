"""One call from a person's own mesh and a motion to the posed mesh(es): :func:`transfer`.

The whole method of the paper on an arbitrary character, in the order the paper runs it, each step a
module of this package (:mod:`~zptlib.pipeline.check`: read, frame, biped check;
:mod:`~zptlib.pipeline.character`: normalise, shape code, parts; :mod:`~zptlib.pipeline.sources`: the
pose; :func:`~zptlib.fitting.ttt.pose_with_ttt`: TTT and deform; :mod:`~zptlib.pipeline.root_motion`;
settings and values in :mod:`~zptlib.pipeline.config`, the modules in :mod:`~zptlib.pipeline.loading`, what
differs by skeleton in :mod:`~zptlib.pipeline.skeletons`).
This module runs them and re-exports their public names:

1. **Read and normalise** the target (:mod:`zptlib.io.meshio`): any file format the kit reads, any
   scale, up axis and placement, into the canonical frame (metres, Y up, facing +Z, feet on
   ``y = 0``) with the root under the hips (:func:`estimate_root`); large meshes are welded and
   decimated for the fit, the full-resolution mesh is what gets deformed.
2. **Shape code** (paper Sec. 4.1, test time): DeepSDF's reconstruct step over the frozen shape
   decoder (:func:`zptlib.fitting.shape_fit.fit_shape_code`), cached on disk by the mesh's hash.
3. **Parts** (:func:`zptlib.fitting.shape_fit.predict_parts`): what the volume loss pairs points within.
4. **Pose codes** (:func:`resolve_pose`) from a code, a posed source avatar, one of the 28 motion
   clips, a BVH file or the joints of any biped skeleton (:class:`Joints`).
5. **Test-time training** (Sec. 4.3, :func:`zptlib.fitting.ttt.adapt`) on a copy of ``M``, a few poses at a
   time, driven by the source avatar in the same poses.
6. **Deform** every vertex (:func:`zptlib.models.deform_mesh.deform`), add the root motion scaled to the
   character, and go back to the user's frame and scale, vertex order kept.

**Quadrupeds** (issue (H), ``skeleton="quadruped"``, or ``"auto"``: :func:`detect_skeleton`): the
same steps by the quadruped :class:`SkeletonPlan` (:data:`PLANS`), with the quadruped modules (``checkpoints/shape_quadruped_stylized.pt``,
``checkpoints/pose_kinematic_quadruped.pt``, :mod:`zptlib.core.quadruped`) and the quadruped frame of
docs/quadrupeds.md: the up and head directions come from :func:`zptlib.pipeline.body_plan.detect_body_plan`
(or ``up`` / ``forward``), the scale sets the body length (nose to rump, tail excluded) to 1 m and
the root sits on the middle of the body (:func:`quadruped_canonical`); parts come from the quadruped
shape module refined by the average quadruped (not the human); pose sources are the hippo test clips
(:data:`zptlib.core.quadruped.CLIPS`), quadruped pose codes or the average quadruped posed; the driving
avatar of test-time training is the average quadruped; root motion only keeps the lowest point on
the floor (the clips' travel is not stored). Methods: ``"ours"`` and ``"skinning"`` (from the
average quadruped, aligned by body length).

The command line (``python -m zptlib transfer``) is :mod:`zptlib.pipeline.cli`.
"""

from __future__ import annotations

import functools
import time
from dataclasses import replace

import numpy as np

from zptlib.core.skeleton import Joints
from zptlib.core.timing import book, stage
from zptlib.fitting.ttt import DrivingPair, TTTConfig
from zptlib.pipeline.config import (
    METHODS,
    PreparedCharacter,
    QUADRUPED_METHODS,
    REST_POSES,
    SKELETONS,
    SourcePose,
    TTT_METHODS,
    TransferConfig,
    TransferResult,
)
from zptlib.pipeline.check import (
    BIPED_MAX_FOOT_CENTRE,
    BIPED_MAX_HEAD_FORWARD,
    BIPED_MAX_HEAD_OFFSET,
    BIPED_MAX_TORSO_DEPTH,
    BIPED_MIN_TOP_BOTTOM,
    BipedCheck,
    CONVENTION_MIRROR_SHARE,
    HEAD_BANDS,
    ROOT_BAND,
    TORSO_BAND,
    axes_of,
    check_biped,
    estimate_root,
    frame_from_evidence,
    read_target,
)
from zptlib.pipeline.loading import Models, driving_code, source_avatar
from zptlib.pipeline.sources import (
    STRETCH_SHARE,
    default_avatar,
    effective_rest_pose,
    from_own_rest,
    posed_avatar,
)
from zptlib.pipeline.character import driving_fit, fit_cached, quadruped_canonical, shape_cache_dir
from zptlib.pipeline.root_motion import CONTACT_BAND, leg_scale, root_motion
from zptlib.pipeline import skeletons
from zptlib.pipeline.skeletons import (
    PLANS,
    SkeletonPlan,
    detect_skeleton,
    list_motions,
    plan,
    prepare_character,
    resolve_pose,
)

__all__ = [
    "TTTConfig",
    "BIPED_MAX_FOOT_CENTRE",
    "BIPED_MAX_HEAD_FORWARD",
    "BIPED_MAX_HEAD_OFFSET",
    "BIPED_MAX_TORSO_DEPTH",
    "BIPED_MIN_TOP_BOTTOM",
    "BipedCheck",
    "CONTACT_BAND",
    "CONVENTION_MIRROR_SHARE",
    "HEAD_BANDS",
    "Joints",
    "METHODS",
    "Models",
    "PLANS",
    "PreparedCharacter",
    "QUADRUPED_METHODS",
    "REST_POSES",
    "ROOT_BAND",
    "SKELETONS",
    "STRETCH_SHARE",
    "SkeletonPlan",
    "SourcePose",
    "TORSO_BAND",
    "TTT_METHODS",
    "TransferConfig",
    "TransferResult",
    "axes_of",
    "check_biped",
    "default_avatar",
    "detect_skeleton",
    "driving_code",
    "driving_fit",
    "effective_rest_pose",
    "estimate_root",
    "fit_cached",
    "frame_from_evidence",
    "from_own_rest",
    "leg_scale",
    "list_motions",
    "load_models",
    "plan",
    "posed_avatar",
    "prepare_character",
    "quadruped_canonical",
    "read_target",
    "resolve_pose",
    "root_motion",
    "shape_cache_dir",
    "source_avatar",
    "transfer",
]


@functools.wraps(skeletons.load_models)
def load_models(*args, **kwargs) -> Models:
    # The command line and the batches load through this name: timed as the "model loading" stage
    # of a zptlib.core.timing recording (nothing else differs from skeletons.load_models).
    with stage("model loading"):
        return skeletons.load_models(*args, **kwargs)


def transfer(target, pose, *, frames=None, config: TransferConfig = TransferConfig(), models: Models | None = None,
             character: PreparedCharacter | None = None, progress: bool = True,
             skeleton: str | None = None) -> TransferResult:  # fmt: skip
    """Pose a character, given as a mesh in any frame, with a pose or a motion: the whole method.

    Parameters
    ----------
    target : a mesh path (OBJ, PLY, STL, OFF, GLB/GLTF/VRM: a scene's meshes are merged, a rigged
        file read in its bind pose), a ``trimesh`` mesh or scene, or ``(vertices, faces)``; any scale,
        up axis and placement (:class:`TransferConfig` overrides the detection).
    pose : a pose code, a posed source avatar, a motion name, a ``.bvh`` path or :class:`Joints`
        (see :func:`resolve_pose`), or an already resolved :class:`SourcePose`.
    frames : frames of a clip (indices or a slice; default all).
    config : :class:`TransferConfig` (``config.method`` picks ours or a baseline).
    models : :func:`load_models` (default: the committed checkpoints of ``config.method``).
    character : a :class:`PreparedCharacter` from an earlier call on the same target (skips
        steps 1-3; ``target`` is then ignored).
    progress : show progress bars.
    skeleton : overrides ``config.skeleton``: ``"human"``, ``"quadruped"`` (the quadruped modules,
        see the module docstring) or ``"auto"`` (:func:`detect_skeleton`).

    Returns
    -------
    :class:`TransferResult`: the posed meshes ``(T, V, 3)`` in the user's frame and units, vertex
    order kept, and what was found on the way. The input file is only read.

    Raises
    ------
    ValueError
        A bad mesh (unreadable, empty, no faces, NaN, a point cloud, flat) or a pose source that
        cannot be read; the message names the problem.
    """
    from tqdm.auto import tqdm

    from zptlib.fitting.ttt import PoseBatching, pose_with_ttt
    from zptlib.models.fitted_character import FittedCharacter

    t0 = time.perf_counter()
    if skeleton is not None:
        config = replace(config, skeleton=skeleton)
    if models is None:
        sk = config.skeleton
        if sk == "auto":
            sk = character.skeleton if character is not None else detect_skeleton(target)
        models = load_models(method=config.method, skeleton=sk)
    timings: dict[str, float] = {}
    if character is None:
        prep_config = replace(config, rest_pose=effective_rest_pose(config, pose))
        character = prepare_character(target, config=prep_config, models=models)
    timings["prepare"] = time.perf_counter() - t0
    t = time.perf_counter()
    src = pose if isinstance(pose, SourcePose) else resolve_pose(
        pose, frames=frames, prior=models.prior, iterations=config.pose_iterations, seed=config.seed
    )  # fmt: skip
    if src.rest_relative and character.arm_lift is not None:
        src = replace(src, poses=from_own_rest(src.poses, character.arm_lift))
    timings["pose"] = time.perf_counter() - t

    T = src.num_frames
    fit = character.shape_fit
    h = character.height
    out = np.empty((T, len(character.canonical), 3), dtype=np.float32)
    histories: list[dict] = []
    t_ttt = t_def = 0.0
    ttt = config.ttt and config.method in TTT_METHODS
    labels = character.parts if config.method == "part-level" else None
    if config.method == "part-level" and models.pose_model.config.part_source != "labels":
        raise ValueError(
            "method 'part-level' needs a pose checkpoint with part_source='labels' (part_level.pt)"
        )
    if config.method == "skinning":
        t = time.perf_counter()
        from zptlib.models.baselines import skinning_transfer

        with stage("deform"):
            rig = skinning_transfer((character.canonical, character.faces), reference=models.avatar)
            for i in range(0, T, 64):
                out[i : i + 64] = rig.pose(src.poses[i : i + 64])
        t_def = time.perf_counter() - t
    else:
        drive = None
        if ttt:
            with stage("driving avatar fit"):
                a, d = source_avatar(models), driving_fit(models, config.seed, config.cache)
            drive = DrivingPair(a.vertices, src.avatar_posed, d.code, d.local)
        fitted = FittedCharacter(
            character.fit_vertices, character.fit_faces, fit.code, character.fit_parts, local=fit.local, height=h,
            output=(character.canonical, character.faces, labels),
        )  # fmt: skip
        bar = tqdm(total=T, desc="posing", unit="frame", disable=not progress or T < 2, leave=False)
        use_rotations = config.source_rotations and models.pose_model.config.kinematic
        with stage("TTT"):
            posed = pose_with_ttt(
                models.pose_model, fitted, src.codes, drive, config=config.ttt_config if ttt else None,
                shape_model=models.shape_model, poses=src.poses if use_rotations else None,
                batching=PoseBatching(batch=config.ttt_batch, deform_chunk=config.deform_chunk),
                on_batch=lambda done, total: bar.update(done - bar.n),
            )  # fmt: skip
            book("deform", posed.deform_seconds)  # the rest of the call is TTT (and its preparation)
        bar.close()
        out, histories = posed.vertices, posed.histories
        t_ttt, t_def = posed.ttt_seconds, posed.deform_seconds
    timings["ttt"], timings["deform"] = t_ttt, t_def

    if config.root_motion:
        out = plan(models.skeleton).place(out, src, character)
    user = character.normalisation.invert(out)
    timings["total"] = time.perf_counter() - t0
    return TransferResult(
        user, character.faces, out, character, src, histories, timings, list(character.notes)
    )
