"""Step 4, the pose source: any supported source turned into pose codes and the source avatar posed
by them: a code, a posed avatar, a motion clip, a BVH file, the joints of any rig (each bone turned
from its own rest, :func:`effective_rest_pose`, :func:`from_own_rest`) for the human skeleton
(:func:`resolve_human_pose`); a clip, a code, the average animal posed or an animal rig's joints for
the quadruped one (:func:`resolve_quadruped_pose`). :func:`zptlib.pipeline.skeletons.resolve_pose` picks one by the
prior's skeleton. The pose codes fitted to a human clip's frames are kept on disk (:func:`pose_cache_dir`):
a clip's frames are fitted once per machine."""

from __future__ import annotations

import hashlib
import os
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch

from zptlib.core.skeleton import Joints
from zptlib.core.timing import stage
from zptlib.pipeline.config import SourcePose, TransferConfig


#: A source bone whose length differs from its rest length by more than this share is stretched (its
#: child slides: a translation channel), not turned; the retargeting error counts it apart.
STRETCH_SHARE = 0.02


def _frames(n: int, frames) -> np.ndarray:
    if frames is None:
        return np.arange(n)
    if isinstance(frames, slice):
        idx = np.arange(n)[frames]
    else:
        idx = np.atleast_1d(np.asarray(frames, dtype=np.int64))
    if len(idx) == 0:
        raise ValueError("frames selects no frame")
    if (idx < -n).any() or (idx >= n).any():
        raise ValueError(f"frames {idx.tolist()} out of range for a clip of {n} frames")
    return idx % n


@lru_cache(maxsize=1)
def default_avatar():
    from zptlib.core.body import average_human

    with stage("average human"):
        return average_human()


def _motions_on_disk():
    """The built motion clips of the current preset, else of the other (the 28 test clips are the
    same in both): a list of :class:`~zptlib.core.pose.Motion`."""
    from zptlib.io.datasets import load_motions
    from zptlib.core.presets import PRESETS, preset_name

    missing = None
    for preset in [preset_name()] + [p for p in PRESETS if p != preset_name()]:
        try:
            return load_motions(preset)
        except FileNotFoundError as e:
            missing = e
    raise FileNotFoundError(f"no motion clips on disk: {missing}")


def _find_motion(name: str):
    clips = {m.name: m for m in _motions_on_disk()}
    if name not in clips:
        raise ValueError(f"unknown motion {name!r}; motions are {tuple(clips)}")
    return clips[name]


def human_motions() -> list[tuple[str, int]]:
    """The built-in human motion clips: ``(name, frames)`` each, in clip order."""
    return [(m.name, len(m.poses)) for m in _motions_on_disk()]


def quadruped_motions() -> list[tuple[str, int]]:
    """The quadruped clips (:data:`zptlib.core.quadruped.CLIPS`): ``(name, frames)`` each."""
    return animal_motions("quadruped")


def creature_motions() -> list[tuple[str, int]]:
    """The creature clips (:data:`zptlib.core.creature.CLIPS`): ``(name, frames)`` each."""
    return animal_motions("creature")


def animal_motions(skeleton: str) -> list[tuple[str, int]]:
    """An animal skeleton's built-in clips: ``(name, frames)`` each, in clip order."""
    from zptlib.core.animal import animal

    kind = animal(skeleton)
    return [(name, len(kind.clip_poses(name))) for name in kind.clips]


def posed_avatar(poses: np.ndarray) -> np.ndarray:
    """The source avatar (:func:`zptlib.core.body.average_human`) posed by its skeleton: poses
    ``(J, 3)`` or ``(T, J, 3)`` float axis-angles -> ``(T, Vs, 3)`` float32 vertices, a pose source
    :func:`resolve_human_pose` takes."""
    from zptlib.core.pose import pose_character

    with torch.no_grad():
        return pose_character(default_avatar(), poses).vertices.numpy().astype(np.float32)


def pose_cache_dir() -> Path:
    """Where the pose codes fitted to a motion clip's frames are cached:
    ``pose_codes`` in :func:`zptlib.core.body.cache_dir` (with the average human)."""
    from zptlib.core.body import cache_dir

    return cache_dir() / "pose_codes"


def _clip_fit_key(poses: np.ndarray, prior, avatar, config, seed: int) -> str:
    """Hash of everything a clip's pose-code fit reads: the frames' rotations, the avatar posed by
    them, the prior's weights, the fit's settings, seed and code, and torch's version."""
    import zptlib.core.kinematics as kinematics
    import zptlib.core.lbs as lbs
    import zptlib.fitting.pose_fit as pose_fit
    import zptlib.models.pose_prior as pose_prior

    h = hashlib.sha256()
    for a in (poses, avatar.vertices, avatar.faces, avatar.weights, avatar.joints):
        h.update(np.ascontiguousarray(a).tobytes())
    for name, t in prior.state_dict().items():
        h.update(name.encode())
        h.update(t.detach().cpu().contiguous().numpy().tobytes())
    h.update(f"{config!r} {seed} {torch.__version__}".encode())
    # The fit's own code and the code it poses and decodes by: an edited fit refits rather than serve
    # codes the code would not make.
    for module in (pose_fit, pose_prior, kinematics, lbs):
        h.update(Path(module.__file__).read_bytes())
    return h.hexdigest()[:32]


def _fit_clip(joints, posed, poses, prior, avatar, seed: int, iterations: int, cache: bool):
    """``(codes, vertex error)`` of :func:`zptlib.fitting.pose_fit.fit_pose_code` on a clip's frames,
    read from :func:`pose_cache_dir` when an earlier process fitted the same (the arrays as they were
    fitted, bit for bit); a missing, corrupt or unwritable cache only costs the fit."""
    from zptlib.fitting.pose_fit import PoseCodeFitConfig, fit_pose_code

    config = PoseCodeFitConfig(iterations=iterations)
    path = pose_cache_dir() / f"{_clip_fit_key(poses, prior, avatar, config, seed)}.npz" if cache else None
    if path is not None and path.is_file():
        try:
            with np.load(path, allow_pickle=False) as z:
                return z["codes"], z["vertex_error"]
        except Exception:  # a corrupt entry is refitted, never trusted
            path.unlink(missing_ok=True)
    fit = fit_pose_code(joints, posed, model=prior, avatar=avatar, seed=seed, config=config)
    if path is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            # Per process: two processes fitting one clip never write the same temporary file.
            tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")
            np.savez(tmp, codes=fit.codes, vertex_error=fit.vertex_error)
            tmp.replace(path)  # atomic: a reader never sees half a file
        except OSError:
            pass
    return fit.codes, fit.vertex_error


@stage("pose source")
def resolve_human_pose(pose, *, frames=None, prior=None, iterations: int = 100, seed: int = 0,
                       cache: bool = True) -> SourcePose:  # fmt: skip
    """Turn any supported pose source into pose codes and the source avatar posed by them.

    Parameters
    ----------
    pose : one of

        - a pose code, ``(32,)`` or ``(T, 32)`` float;
        - a posed source avatar, ``(Vs, 3)`` or ``(T, Vs, 3)`` float vertices of
          :func:`zptlib.core.body.average_human` (its pose code is fitted on the vertices);
        - the name of one of the 28 motion clips (``"walk"``; ``zptlib.io.datasets.load_motions``);
        - a path to a ``.bvh`` file (CMU or Mixamo bone names, or ours);
        - :class:`Joints`, joint positions of any biped skeleton (fitted by bone directions).
    frames : which frames of a clip (indices or a slice; default all).
    prior : the pose prior (default: the committed one).
    iterations : steps of the pose-code fits.
    seed : seeds the fits.
    cache : keep the pose codes fitted to a clip's frames on disk (:func:`pose_cache_dir`, keyed by
        what the fit reads), so the same frames are fitted once per machine.

    Returns
    -------
    :class:`SourcePose`.
    """
    from zptlib.fitting.pose_fit import PoseCodeFitConfig, fit_pose_code
    from zptlib.models.pose_prior import load_pose_prior

    prior = prior or load_pose_prior()
    d = prior.cfg.latent_dim
    avatar = default_avatar()
    if isinstance(pose, (str, Path)) and str(pose).lower().endswith(".bvh"):
        from zptlib.io.bvh import canonical_positions, canonical_rotations, read_bvh, rest_positions

        bvh = read_bvh(pose)
        # Each bone turned from the file's own rest (its OFFSET chain), as animators retarget.
        joints = Joints(canonical_positions(bvh), tuple(bvh.names), name_map="auto", fps=bvh.fps,
                        rest=rest_positions(bvh), rotations=canonical_rotations(bvh))  # fmt: skip
        out = resolve_human_pose(joints, frames=frames, prior=prior, iterations=iterations, seed=seed)
        out.kind, out.name = "bvh", Path(pose).stem
        return out
    if isinstance(pose, str):
        motion = _find_motion(pose)
        idx = _frames(len(motion.poses), frames)
        poses = np.asarray(motion.poses, dtype=np.float32)[idx]
        from zptlib.core.pose import pose_character

        with torch.no_grad():
            body = pose_character(avatar, poses)
        posed = body.vertices.numpy().astype(np.float32)
        joints = body.joints.numpy()
        codes, vertex_error = _fit_clip(joints, posed, poses, prior, avatar, seed, iterations, cache)
        transl = np.asarray(motion.transl, dtype=np.float32)[idx]
        # PoseFit.mpve_cm's formula, on the fitted (or cached) errors.
        return SourcePose(codes, poses, transl, posed, "motion", float(getattr(motion, "fps", 30.0)),
                          {"vertex cm": float(vertex_error.mean() * 100)}, motion.name)  # fmt: skip
    if isinstance(pose, Joints):
        from zptlib.fitting.pose_fit import fit_bone_directions

        pos = np.asarray(pose.positions, dtype=np.float64)
        pos = pos[None] if pos.ndim == 2 else pos
        idx = _frames(len(pos), frames)
        transl = _joint_root_motion(pos[idx], pose, avatar)
        if pose.rest is not None:
            return _rest_relative_pose(pos[idx], pose, prior, avatar, transl, seed, _rotations_of(pose, idx))
        bf = fit_bone_directions(pos[idx], pose.names, name_map=pose.name_map, model=prior, avatar=avatar,
                                 seed=seed, progress=False)  # fmt: skip
        poses = np.asarray(bf.poses, dtype=np.float32)
        return SourcePose(np.asarray(bf.codes, np.float32), poses, transl, posed_avatar(poses), "joints",
                          pose.fps, {"bone deg": float(np.mean(bf.direction_error_deg))})  # fmt: skip
    try:
        arr = np.asarray(getattr(pose, "vertices", pose), dtype=np.float32)
    except (TypeError, ValueError):
        raise ValueError(f"unsupported pose source of type {type(pose).__name__}") from None
    if not np.isfinite(arr).all():
        raise ValueError("the pose contains NaN or infinite values")
    if arr.shape[-1] == d and arr.ndim in (1, 2):
        codes = arr.reshape(-1, d)[_frames(len(arr.reshape(-1, d)), frames)]
        poses = prior.decode(codes)
        return SourcePose(codes, poses, np.zeros((len(codes), 3), np.float32), posed_avatar(poses), "code")
    nv = avatar.num_vertices
    if arr.shape[-2:] == (nv, 3) and arr.ndim in (2, 3):
        arr = arr.reshape(-1, nv, 3)[_frames(len(arr.reshape(-1, nv, 3)), frames)]
        fit = fit_pose_code(
            None, arr, model=prior, avatar=avatar, seed=seed, config=PoseCodeFitConfig(iterations=iterations)
        )
        transl = np.asarray(fit.transl, dtype=np.float32)
        return SourcePose(fit.codes, fit.measured_poses, transl, arr - transl[:, None], "avatar mesh", 30.0,
                          {"vertex cm": fit.mpve_cm})  # fmt: skip
    raise ValueError(
        f"cannot read a pose from an array of shape {arr.shape}: give a ({d},) or (T, {d}) pose code, a "
        f"({nv}, 3) or (T, {nv}, 3) posed source avatar, a motion name, a .bvh path or Joints"
    )


def _rest_relative_pose(
    pos: np.ndarray, pose: Joints, prior, avatar, transl: np.ndarray, seed: int, rotations=None
) -> SourcePose:
    """:class:`SourcePose` of joints with their own rest: the rotations exactly (each bone turned
    from the source's rest), the pose code fitted to the avatar posed by them (for TTT's ``L_dr``
    and the decoded-rotation interface)."""
    from zptlib.core import lbs
    from zptlib.fitting.pose_fit import fit_bone_directions, rest_relative_rotations
    from zptlib.core.skeleton import HUMAN

    rest = _rest_of(pose)
    g = rest_relative_rotations(pos, rest, pose.names, pose.name_map, avatar=avatar, rotations=rotations,
                                rotation_names=pose.rotation_names)  # fmt: skip
    poses = lbs.global_to_local(g, HUMAN.parents)
    with torch.no_grad():
        rot = lbs.axis_angle_to_matrix(torch.as_tensor(poses))
        rest_j = torch.as_tensor(np.asarray(avatar.joints), dtype=torch.float32)
        joints = lbs.joint_chain(rot, rest_j, HUMAN.parents)[0].numpy()
    body = posed_avatar(poses)
    bf = fit_bone_directions(joints, HUMAN.joint_names, model=prior, avatar=avatar, seed=seed, progress=False)
    fit_error = _retarget_error(
        pos, rest, pose, g, rotations, HUMAN, {"bone deg (code)": float(np.mean(bf.direction_error_deg))}
    )
    return SourcePose(np.asarray(bf.codes, np.float32), poses, transl, body, "joints", pose.fps, fit_error,
                      rest_relative=True)  # fmt: skip


def _rest_of(pose: Joints) -> np.ndarray:
    """(J, 3) float64 ``pose.rest``, checked against its names."""
    rest = np.asarray(pose.rest, dtype=np.float64)
    if rest.shape != (len(pose.names), 3) or not np.isfinite(rest).all():
        raise ValueError(f"Joints.rest must be ({len(pose.names)}, 3) finite positions, got {rest.shape}")
    return rest


def _rotations_of(pose: Joints, idx) -> np.ndarray | None:
    """(B, J', 3, 3) float64 ``pose.rotations`` at the frames ``idx``, or None."""
    if pose.rotations is None:
        return None
    rot = np.asarray(pose.rotations, dtype=np.float64)
    return (rot[None] if rot.ndim == 3 else rot)[idx]


def _retarget_error(pos, rest, pose: Joints, g, rotations, skeleton, code_error: dict) -> dict[str, float]:
    """:attr:`SourcePose.fit_error` of rest-relative rotations ``g``: ``"bone deg"`` and ``"bone deg p95"``
    (:func:`zptlib.fitting.pose_fit.rest_relative_error`), ``code_error`` (the pose code's fit), then
    ``"stretched bones %"``."""
    from zptlib.core.skeleton import resolve_joint_names
    from zptlib.fitting.pose_fit import rest_relative_error

    seated = None
    if rotations is not None and pose.rotation_names is not None:

        def ours(names):
            return set(
                resolve_joint_names(list(names), pose.name_map, skeleton=skeleton).joint_index.tolist()
            )

        seated = ours(pose.rotation_names) - ours(pose.names)
    err = rest_relative_error(pos, rest, pose.names, pose.name_map, g, seated, skeleton=skeleton)
    # A bone the source stretches (a translation channel on its child: a rig that slides its legs)
    # changes direction without a turn; its error is the source's, so it is counted apart.
    stretched = _stretched_bones(pos, rest, pose.names, pose.name_map, skeleton)
    rigid = err[~stretched] if (~stretched).any() else np.zeros(1)
    return {"bone deg": float(rigid.mean()), "bone deg p95": float(np.percentile(rigid, 95)), **code_error,
            "stretched bones %": 100.0 * float(stretched.mean())}  # fmt: skip


def _stretched_bones(pos, rest, names, name_map, skeleton=None) -> np.ndarray:
    """(B, nbones) bool: bones whose length differs from their rest length by more than
    :data:`STRETCH_SHARE` (the bones of :func:`zptlib.fitting.pose_fit.rest_relative_error`)."""
    from zptlib.core.skeleton import HUMAN
    from zptlib.fitting.pose_fit import target_bones

    skel = HUMAN if skeleton is None else skeleton
    posed_vec, _, _, _ = target_bones(pos, names, name_map, skel)
    rest_vec, _, _, _ = target_bones(np.asarray(rest, dtype=np.float64)[None], names, name_map, skel)
    length = np.linalg.norm(posed_vec, axis=-1)
    rest_len = np.linalg.norm(rest_vec[0], axis=-1)
    return np.abs(length - rest_len[None]) > STRETCH_SHARE * rest_len[None]


def effective_rest_pose(config: TransferConfig, pose) -> str:
    """``config.rest_pose``, with ``"auto"`` read as ``"as-is"`` for a pose source that turns bones
    from its own rest (:class:`Joints` with ``rest``, a BVH file, or such a resolved :class:`SourcePose`)."""
    relative = (
        (isinstance(pose, Joints) and pose.rest is not None)
        or (isinstance(pose, SourcePose) and pose.rest_relative)
        or (isinstance(pose, (str, Path)) and str(pose).lower().endswith(".bvh"))  # its OFFSETs are its rest
    )
    return "as-is" if config.rest_pose == "auto" and relative else config.rest_pose


def from_own_rest(poses: np.ndarray, arm_lift: tuple[float, float]) -> np.ndarray:
    """Rest-relative poses for a target whose arms were raised from its rest by ``arm_lift``
    degrees (:attr:`PreparedCharacter.arm_lift`): ``G = G_pose G_lift^T`` per joint, so the source's
    rest keeps the target at its own (A-pose) rest and every bone turns from there.

    Parameters
    ----------
    poses : (T, 21, 3) float axis-angle poses relative to the rest.
    arm_lift : (left, right) degrees of :func:`zptlib.pipeline.rest_pose.raise_arms_pose`.

    Returns
    -------
    (T, 21, 3) float32 poses relative to the raised (T-pose) rest the method works from.
    """
    from zptlib.core import lbs
    from zptlib.pipeline.rest_pose import raise_arms_pose
    from zptlib.core.skeleton import HUMAN

    def globals_of(aa: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            rot = lbs.axis_angle_to_matrix(torch.as_tensor(np.asarray(aa, np.float32)))
            return (
                lbs.joint_chain(rot, torch.zeros(HUMAN.num_joints, 3), HUMAN.parents)[1]
                .numpy()
                .astype(np.float64)
            )

    g = globals_of(poses) @ np.swapaxes(globals_of(raise_arms_pose(*arm_lift)), -1, -2)
    return lbs.global_to_local(g, HUMAN.parents)


@stage("pose source")
def resolve_quadruped_pose(
    pose, *, frames=None, prior=None, iterations: int = 100, seed: int = 0
) -> SourcePose:
    """:func:`resolve_human_pose` for the quadruped skeleton: a hippo test clip's name, quadruped pose
    codes, the average quadruped posed (``(Vs, 3)`` / ``(T, Vs, 3)``) or the joints of any animal rig
    with its rest (:class:`Joints` with ``rest``, names of :data:`zptlib.core.skeleton.QUADRUPED`:
    :func:`zptlib.io.rig_motion.rig_joints` of a rigged file's clip with ``skeleton="quadruped"``);
    each bone turned from the rig's own rest, as for a human (:func:`_rest_relative_pose`). No BVH
    (a human skeleton's format here). ``prior`` defaults to the committed quadruped prior."""
    return resolve_animal_pose(
        pose, "quadruped", frames=frames, prior=prior, iterations=iterations, seed=seed
    )


@stage("pose source")
def resolve_creature_pose(
    pose, *, frames=None, prior=None, iterations: int = 100, seed: int = 0
) -> SourcePose:
    """:func:`resolve_quadruped_pose` for two-legged creatures: a creature clip's name
    (:data:`zptlib.core.creature.CLIPS`), creature pose codes, the average creature posed, or an animal
    rig's joints with its rest read onto :data:`zptlib.core.skeleton.CREATURE` (``rig_joints(...,
    skeleton="creature")``). ``prior`` defaults to the committed creature prior."""
    return resolve_animal_pose(pose, "creature", frames=frames, prior=prior, iterations=iterations, seed=seed)


def resolve_animal_pose(pose, skeleton: str, *, frames=None, prior=None, iterations: int = 100, seed: int = 0
                        ) -> SourcePose:  # fmt: skip
    """The pose sources of an animal skeleton (:func:`resolve_quadruped_pose`), by its
    :class:`~zptlib.core.animal.Animal` record."""
    from zptlib.core.animal import animal
    from zptlib.core.pose import FPS, pose_character
    from zptlib.core.quadruped import body_length
    from zptlib.fitting.pose_fit import PoseCodeFitConfig, fit_pose_code
    from zptlib.models.pose_prior import load_pose_prior

    kind = animal(skeleton)
    CLIPS, clip_poses, noun = kind.clips, kind.clip_poses, kind.noun
    prior = prior or load_pose_prior(kind.prior_checkpoint)
    avatar = kind.average()
    d, nv = prior.cfg.latent_dim, avatar.num_vertices
    cm = 100.0 / body_length(avatar)
    if isinstance(pose, Joints):
        if pose.rest is None:
            raise ValueError(
                f"a {noun} is posed from an animal rig's joints with the rig's rest (Joints(rest=...)): "
                "each bone is turned from its own rest; a rigged file's clip gives both (--motion-from FILE:CLIP)"
            )
        return _animal_from_joints(pose, frames, prior, avatar, iterations, seed, cm)
    if isinstance(pose, Path) or (isinstance(pose, str) and pose.lower().endswith(".bvh")):
        raise ValueError(
            f"a {noun} is posed by a {skeleton} clip {CLIPS}, an animal rig's clip (--motion-from FILE:CLIP), "
            f"{skeleton} pose codes ({d},) / (T, {d}) or the average {skeleton} posed ({nv}, 3) / (T, {nv}, 3); "
            "BVH files are read as human skeletons"
        )
    if isinstance(pose, str):
        all_poses = clip_poses(pose)  # names the clips when unknown
        poses = all_poses[_frames(len(all_poses), frames)]
        with torch.no_grad():
            posed = pose_character(avatar, poses)
        verts = posed.vertices.numpy().astype(np.float32)
        fit = fit_pose_code(
            posed.joints.numpy(),
            verts,
            model=prior,
            avatar=avatar,
            seed=seed,
            config=PoseCodeFitConfig(iterations=iterations),
        )
        return SourcePose(fit.codes, poses, np.zeros((len(poses), 3), np.float32), verts, "motion", FPS,
                          {"vertex cm": float(np.mean(fit.vertex_error)) * cm}, pose)  # fmt: skip
    try:
        arr = np.asarray(getattr(pose, "vertices", pose), dtype=np.float32)
    except (TypeError, ValueError):
        raise ValueError(f"unsupported pose source of type {type(pose).__name__}") from None
    if not np.isfinite(arr).all():
        raise ValueError("the pose contains NaN or infinite values")
    if arr.shape[-1] == d and arr.ndim in (1, 2):
        codes = arr.reshape(-1, d)[_frames(len(arr.reshape(-1, d)), frames)]
        poses = np.asarray(prior.decode(codes), dtype=np.float32)
        with torch.no_grad():
            verts = pose_character(avatar, poses).vertices.numpy().astype(np.float32)
        return SourcePose(codes, poses, np.zeros((len(codes), 3), np.float32), verts, "code")
    if arr.shape[-2:] == (nv, 3) and arr.ndim in (2, 3):
        arr = arr.reshape(-1, nv, 3)[_frames(len(arr.reshape(-1, nv, 3)), frames)]
        fit = fit_pose_code(
            None, arr, model=prior, avatar=avatar, seed=seed, config=PoseCodeFitConfig(iterations=iterations)
        )
        transl = np.asarray(fit.transl, dtype=np.float32)
        return SourcePose(fit.codes, fit.poses, transl, arr - transl[:, None], "avatar mesh", 30.0,
                          {"vertex cm": float(np.mean(fit.vertex_error)) * cm})  # fmt: skip
    raise ValueError(
        f"cannot read a {skeleton} pose from an array of shape {arr.shape}: give a ({d},) or (T, {d}) pose code, "
        f"a ({nv}, 3) or (T, {nv}, 3) posed average {skeleton} or a clip name {CLIPS}"
    )


def _animal_from_joints(
    pose: Joints, frames, prior, avatar, iterations: int, seed: int, cm: float
) -> SourcePose:
    """:class:`SourcePose` of an animal rig's joints with their rest: the rotations exactly (each
    bone turned from the rig's rest, the root free), the animal prior's code fitted to the
    average animal posed by them (for a module that reads codes, and TTT's ``L_dr``); the skeleton
    is the avatar's."""
    from zptlib.core import lbs
    from zptlib.core.pose import pose_character
    from zptlib.fitting.pose_fit import (
        PoseCodeFitConfig,
        fit_pose_code,
        rest_relative_rotations,
    )

    skel = avatar.skeleton  # the quadruped's or the creature's (one topology)
    pos = np.asarray(pose.positions, dtype=np.float64)
    pos = pos[None] if pos.ndim == 2 else pos
    idx = _frames(len(pos), frames)
    pos, rot, rest = pos[idx], _rotations_of(pose, idx), _rest_of(pose)
    g = rest_relative_rotations(pos, rest, pose.names, pose.name_map, avatar=avatar, rotations=rot,
                                rotation_names=pose.rotation_names, skeleton=skel)  # fmt: skip
    poses = lbs.global_to_local(g, skel.parents).astype(np.float32)
    with torch.no_grad():
        body = pose_character(avatar, poses)
    verts = body.vertices.numpy().astype(np.float32)
    fit = fit_pose_code(body.joints.numpy(), verts, model=prior, avatar=avatar, seed=seed,
                        config=PoseCodeFitConfig(iterations=iterations))  # fmt: skip
    fit_error = _retarget_error(
        pos, rest, pose, g, rot, skel, {"vertex cm (code)": float(np.mean(fit.vertex_error)) * cm}
    )
    transl = _joint_root_motion(pos, pose, avatar, skel)
    return SourcePose(np.asarray(fit.codes, np.float32), poses, transl, verts, "joints", pose.fps, fit_error,
                      rest_relative=True)  # fmt: skip


#: The leg chain whose length scales a joint clip's root travel to the avatar's, per skeleton.
_ROOT_LEG = {
    "human": ("upperleg.L", "lowerleg.L", "foot.L"),
    "quadruped": ("back_upper.L", "back_lower.L", "back_foot.L"),
    "creature": ("back_upper.L", "back_lower.L", "back_foot.L"),
}


def _joint_root_motion(pos: np.ndarray, joints: Joints, avatar, skeleton=None) -> np.ndarray:
    """Root translation of a joint clip in the avatar's metres: the pelvis's displacement from the
    first frame, scaled by the avatar's leg length over the skeleton's (proportions differ)."""
    from zptlib.core.skeleton import HUMAN, resolve_joint_names

    skel = HUMAN if skeleton is None else skeleton
    match = resolve_joint_names(joints.names, joints.name_map, skeleton=skel)
    col = dict(zip(match.joint_names(skel), match.source_index.tolist()))
    pelvis = pos[:, col["pelvis"]]
    scale = 1.0
    leg = [n for n in _ROOT_LEG[skel.name] if n in col]
    if len(leg) >= 2:
        theirs = sum(np.linalg.norm(pos[0, col[a]] - pos[0, col[b]]) for a, b in zip(leg, leg[1:]))
        aj = avatar.joints
        ours = sum(np.linalg.norm(aj[skel.joint_names.index(a)] - aj[skel.joint_names.index(b)])
                   for a, b in zip(leg, leg[1:]))  # fmt: skip
        scale = ours / max(theirs, 1e-9)
    return ((pelvis - pelvis[:1]) * scale).astype(np.float32)
