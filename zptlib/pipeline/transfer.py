"""One call from a person's own mesh and a motion to the posed mesh(es): :func:`transfer`.

The whole method of the paper on an arbitrary character, in the order the paper runs it:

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
6. **Deform** every vertex (:func:`zptlib.models.pose_deform.deform`), add the root motion scaled to the
   character, and go back to the user's frame and scale, vertex order kept.

**Quadrupeds** (issue (H), ``skeleton="quadruped"``, or ``"auto"``: :func:`detect_skeleton`): the
same steps with the quadruped modules (``checkpoints/shape_quadruped_stylized.pt``,
``checkpoints/pose_deform_quadruped_stylized.pt``, :mod:`zptlib.core.quadruped`) and the quadruped frame of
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

import hashlib
import os
import time
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch

from zptlib import REPO_ROOT
from zptlib.core import mesh as meshlib
from zptlib.models.pose_deform import COMMITTED_CHECKPOINTS
from zptlib.core.skeleton import Joints
from zptlib.fitting.ttt import DrivingPair, TTTConfig

__all__ = ["Joints", "SourcePose", "TransferConfig", "TransferResult", "PreparedCharacter", "Models",
           "BipedCheck", "check_biped", "estimate_root", "leg_scale", "root_motion", "list_motions", "posed_avatar", "resolve_pose", "prepare_character", "transfer", "load_models",
           "SKELETONS", "QUADRUPED_METHODS", "detect_skeleton", "quadruped_canonical"]  # fmt: skip

#: Height band (fractions of the height) whose surface median is the root's (x, z): the legs and
#: hips. Measured on stylized-val and stylized-train (60 characters each): 1.1 % of the height
#: off the rig's root on average (5 % at worst) against 4 % (26 % with a tail or a cape) for the
#: bounding-box centre.
ROOT_BAND = (0.05, 0.6)
#: For pose sources without a floor: rises of the source avatar's lowest point under this share of
#: its height are still contact with the floor (a fitted walk's feet vary by ~5 cm), above it flight.
CONTACT_BAND = 0.04

# Thresholds of :func:`check_biped`, measured on the canonical meshes of stylized-val (24),
# stylized-train (600), stylized-test (28) and the humans (40): 692 bipeds, none rejected, against a
# box, a ball, a torus, a capsule, a table, a tree and two box quadrupeds, all rejected
# (docs/robustness.md):
#: top-bottom asymmetry (:func:`zptlib.io.meshio.asymmetry` along up) below which there is no top
#: unlike the bottom; bipeds 0.53 and up, the box, ball, torus and capsule 0.15 to 0.17.
BIPED_MIN_TOP_BOTTOM = 0.35
#: largest share of the lowest 5 % of the surface within 3 % of the height of the legs' centre
#: line (the gap between two feet); bipeds at most 0.005, the one-base shapes 0.09 to 0.29.
BIPED_MAX_FOOT_CENTRE = 0.02
#: largest sideways offset (fraction of the height) of the top 10 % of the surface from the legs'
#: centre; bipeds (a head above the hips) at most 0.021, the quadrupeds 0.095 and 0.66.
BIPED_MAX_HEAD_OFFSET = 0.05
#: The top bands (fractions of the height) whose surface median is the head's sideways place; the
#: smaller offset counts. With the top 10 % alone a rabbit's tilted ears (0.050) refused a real
#: character (``real-test``); with the top 20 % as well every humanoid of the real suite is at most
#: 0.025 and its quadrupeds at least 0.18.
HEAD_BANDS = (0.9, 0.8)
#: :func:`frame_from_evidence` overrules a file convention whose forward axis is this much more
#: mirror-symmetric than its left-right axis. On the real suite's 33 characters, in their true
#: frames, the left-right axis scores 0.07 to 0.28 and the forward axis 0.32 to 0.88: a character
#: drawn facing sideways swaps them.
CONVENTION_MIRROR_SHARE = 0.5
#: A source bone whose length differs from its rest length by more than this share is stretched (its
#: child slides: a translation channel), not turned; the retargeting error counts it apart.
STRETCH_SHARE = 0.02
#: A horizontal body on two legs (a dinosaur, a bird, a dragon), which the human modules cannot pose:
#: the torso band (:data:`TORSO_BAND` of the height) deeper than this share of the height (1st to
#: 99th percentile along forward), or the top (:data:`HEAD_BANDS`) further forward of the legs than
#: :data:`BIPED_MAX_HEAD_FORWARD`. On real-val the humanoids' torsos are at most 0.59 deep (a
#: big-headed chibi) and the creatures' at least 1.11; the humanoids' heads at most 0.047 forward
#: (synthetic sets: 0.040), the creatures' up to 0.20.
BIPED_MAX_TORSO_DEPTH = 0.8
BIPED_MAX_HEAD_FORWARD = 0.1
TORSO_BAND = (0.4, 0.8)

#: What :func:`transfer` can run, behind the same input handling and output: the method name ->
#: the pose checkpoint it loads (None: no pose module). ``"ours"`` is the paper's method with the
#: committed modules (``TransferConfig.ttt=False`` gives the "w/o TTT" row); ``"paper-recipe"`` the
#: same with the pose module trained on humans only; ``"part-level"`` one rigid transform per
#: predicted part (the NBS/SPT family); ``"skinning"`` the artist's workaround, the average human's
#: skinning weights and skeleton (:func:`zptlib.models.baselines.skinning_transfer`).
METHODS = {
    "ours": COMMITTED_CHECKPOINTS["ours"],
    "paper-recipe": COMMITTED_CHECKPOINTS["paper recipe"],
    "part-level": COMMITTED_CHECKPOINTS["part-level"],
    "skinning": None,
}
#: The methods that run test-time training when ``TransferConfig.ttt`` is on.
TTT_METHODS = ("ours", "paper-recipe")
#: What ``TransferConfig.rest_pose`` takes: raise an A-pose rest to a T-pose first, or not.
REST_POSES = ("auto", "as-is")
#: What ``TransferConfig.skeleton`` takes: the rig of the modules (``"auto"``: :func:`detect_skeleton`).
SKELETONS = ("human", "quadruped", "auto")
#: The methods with quadruped modules (no paper-recipe or part-level module is trained on animals).
QUADRUPED_METHODS = ("ours", "skinning")


# --------------------------------------------------------------------------------------------------
# Configuration and results
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TransferConfig:
    """Settings of :func:`transfer`.

    Attributes
    ----------
    method : one of :data:`METHODS` (``"ours"``; the others are the results tables' baselines).
    ttt : run test-time training (False: ``M`` zero-shot, the "w/o TTT" row; only the methods of
        :data:`TTT_METHODS` have it).
    ttt_config : :class:`~zptlib.fitting.ttt.TTTConfig` (iterations, weights, ``use_volume``, samples).
    ttt_batch : poses adapted together in one TTT run (the batched mode); 1 adapts each pose alone.
        64 keeps a clip of up to 64 frames in one run, one adapted module for all its frames (less
        jitter at the same PMD: docs/temporal.md).
    up, forward, units : the target's frame (``"auto"`` detects them, see :func:`zptlib.io.meshio.to_canonical`).
    max_fit_faces : the fit mesh is decimated below this many faces; the output keeps every vertex.
    root_motion : move the character with the clip and keep it on the floor (:func:`root_motion`;
        False: zero root translation, as the benchmarks' ground truth).
    seed : seeds the shape fit and TTT (same seed, same result).
    cache : cache fitted shape codes on disk (:func:`shape_cache_dir`), keyed by the mesh's hash.
    force_biped : pose a target that :func:`check_biped` says is no biped character (a note
        records it) instead of raising.
    pose_iterations : steps of the pose-code fit for mesh, clip and joint sources.
    deform_chunk : vertices per chunk when deforming (memory: chunk x poses x hidden floats).
    skeleton : ``"human"`` (default), ``"quadruped"`` (the quadruped modules and frame, see the module
        docstring) or ``"auto"`` (:func:`detect_skeleton` on the target).
    rest_pose : ``"auto"`` (default): a human target whose arms both hang at least
        :data:`zptlib.pipeline.rest_pose.A_POSE_MIN_DEG` below the horizontal (an A-pose) is first raised to
        the T-pose the method works from, by the pose module itself, and then fitted and posed (a
        note says so; :mod:`zptlib.pipeline.rest_pose` has the measurements), unless the pose source turns
        bones from its own rest (:class:`Joints` with ``rest``): then the target is turned from its
        own rest as it is, which keeps a source's rest the target's rest exactly and was better on
        7 of the 10 bipeds and creatures of ``real-val`` (:func:`effective_rest_pose`);
        ``"as-is"``: the rest is taken as it is.
    source_rotations : a kinematic pose module (the committed one) turns the joints by the source's
        own rotations (:attr:`SourcePose.poses`: a clip's frames, or measured on a posed avatar
        mesh) instead of by the rotations decoded from the pose code (False: the paper's
        interface, everything through the 32 numbers). Validation (``benchmarks/choose_pose_recipe.py
        --source motion-frames``): clothed-val 0.85 -> 0.61 cm, stylized-val 1.27 -> 0.87 cm. A BVH
        file or joints give no rotations of the avatar's rig: their poses are the fitted codes'
        decoding either way.
    part_fusion : the character's parts (the volume loss's pairs) from ``P`` fused with the pose
        module's blend weights (``predict_parts(fuse=)``; False: ``P`` alone, the paper's). The
        part-level method's module has no blend weights: it takes ``P``'s parts.
    """

    method: str = "ours"
    ttt: bool = True
    ttt_config: TTTConfig = TTTConfig()
    ttt_batch: int = 64
    up: str = "auto"
    forward: str = "auto"
    units: str | float = "auto"
    max_fit_faces: int = 200_000
    root_motion: bool = True
    seed: int = 0
    cache: bool = True
    force_biped: bool = False
    pose_iterations: int = 100
    deform_chunk: int = 2048
    skeleton: str = "human"
    rest_pose: str = "auto"
    source_rotations: bool = True
    part_fusion: bool = True

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {tuple(METHODS)}, got {self.method!r}")
        if self.skeleton not in SKELETONS:
            raise ValueError(f"skeleton must be one of {SKELETONS}, got {self.skeleton!r}")
        if self.skeleton == "quadruped" and self.method not in QUADRUPED_METHODS:
            raise ValueError(
                f"method {self.method!r} has no quadruped module; use one of {QUADRUPED_METHODS}"
            )
        if self.ttt_batch < 1:
            raise ValueError(f"ttt_batch must be >= 1, got {self.ttt_batch}")
        if self.max_fit_faces < 100:
            raise ValueError(f"max_fit_faces must be >= 100, got {self.max_fit_faces}")
        if self.rest_pose not in REST_POSES:
            raise ValueError(f"rest_pose must be one of {REST_POSES}, got {self.rest_pose!r}")


@dataclass
class SourcePose:
    """The target poses as the pose module reads them, and the source avatar in them.

    Attributes
    ----------
    codes : (T, 32) float32 pose codes.
    poses : (T, 21, 3) float32 axis-angle poses: a clip's own frames, measured on a posed avatar
        mesh (:attr:`~zptlib.fitting.pose_fit.PoseFit.measured_poses`), else decoded from the codes.
    transl : (T, 3) float32 root translation of the source avatar (metres; zeros if unknown).
    avatar_posed : (T, Vs, 3) float32 the source avatar in each pose at zero root translation:
        ``L_dr``'s supervision.
    kind : ``"code"``, ``"avatar mesh"``, ``"motion"``, ``"bvh"`` or ``"joints"``.
    fps : frames per second.
    fit_error : mean fitting error (``"joint cm"``, ``"vertex cm"`` or ``"bone deg"`` -> value; for
        rest-relative joints ``"bone deg"`` and ``"bone deg p95"`` are the mean and 95th percentile of
        each source bone's turn from its rest reproduced on the avatar
        (:func:`zptlib.fitting.pose_fit.rest_relative_error`) over the bones the source does not stretch,
        ``"stretched bones %"`` the share it does, ``"bone deg (code)"`` the pose code's).
    name : the clip's name, if any.
    rest_relative : ``poses`` turn each bone from the source's own rest (:class:`Joints` with
        ``rest``): a target whose arms were raised from an A-pose rest is turned from that rest.
    """

    codes: np.ndarray
    poses: np.ndarray
    transl: np.ndarray
    avatar_posed: np.ndarray = field(repr=False)
    kind: str
    fps: float = 30.0
    fit_error: dict[str, float] = field(default_factory=dict)
    name: str = ""
    rest_relative: bool = False

    @property
    def num_frames(self) -> int:
        """T."""
        return len(self.codes)


@dataclass
class PreparedCharacter:
    """A target character read, normalised, fitted and segmented: what every pose reuses.

    Attributes
    ----------
    vertices, faces : (V, 3) float64 and (F, 3) int64, the full-resolution mesh in the user's frame.
    canonical : (V, 3) float32 the same vertices in the canonical frame (root under the hips); after
        a rest-pose correction (``arm_lift``), the rest with its arms raised to a T-pose.
    normalisation : :class:`~zptlib.io.meshio.Normalisation` user frame -> canonical (its ``invert``
        goes back).
    fit_vertices, fit_faces : the welded (and decimated) mesh the code, parts and TTT use.
    vertex_map : (V,) int64 fit vertex of every vertex.
    height : canonical rest height (metres).
    shape_fit : the fitted :class:`~zptlib.fitting.shape_fit.ShapeFit`.
    parts : (V,) int64 predicted part of every vertex; ``fit_parts`` the same on the fit mesh.
    part_names : the K part names.
    mesh_hash : hex digest of the canonical fit mesh (the shape-code cache key).
    cached : the shape code came from the cache.
    notes : what was detected and fixed.
    arm_lift : (left, right) degrees the arms were raised from an A-pose rest
        (``TransferConfig.rest_pose``), or None (the rest was used as it is).
    """

    vertices: np.ndarray = field(repr=False)
    faces: np.ndarray = field(repr=False)
    canonical: np.ndarray = field(repr=False)
    normalisation: object
    fit_vertices: np.ndarray = field(repr=False)
    fit_faces: np.ndarray = field(repr=False)
    vertex_map: np.ndarray = field(repr=False)
    height: float
    shape_fit: object = field(repr=False)
    parts: np.ndarray = field(repr=False)
    fit_parts: np.ndarray = field(repr=False)
    part_names: tuple[str, ...] = field(repr=False)
    mesh_hash: str = ""
    cached: bool = False
    notes: list[str] = field(default_factory=list)
    arm_lift: tuple[float, float] | None = None


@dataclass
class TransferResult:
    """Result of :func:`transfer`.

    Attributes
    ----------
    vertices : (T, V, 3) float64 posed meshes in the user's frame and units, vertex order kept.
    faces : (F, 3) int64, as given.
    canonical : (T, V, 3) float32 the same in the canonical frame (with root motion if asked).
    character : the :class:`PreparedCharacter` (normalisation, shape fit, parts).
    pose : the :class:`SourcePose` (codes, poses, fit error).
    ttt_history : per TTT run, the loss history (:attr:`zptlib.fitting.ttt.TTTResult.history`).
    timings : seconds per stage (``"prepare"``, ``"pose"``, ``"ttt"``, ``"deform"``, ``"total"``).
    notes : every automatic fix and detection, in order.
    """

    vertices: np.ndarray = field(repr=False)
    faces: np.ndarray = field(repr=False)
    canonical: np.ndarray = field(repr=False)
    character: PreparedCharacter = field(repr=False)
    pose: SourcePose = field(repr=False)
    ttt_history: list[dict] = field(repr=False, default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def num_frames(self) -> int:
        """T."""
        return len(self.vertices)

    @property
    def fps(self) -> float:
        """Frames per second of the pose source."""
        return self.pose.fps


# --------------------------------------------------------------------------------------------------
# Models
# --------------------------------------------------------------------------------------------------


@dataclass
class Models:
    """The committed checkpoints :func:`transfer` runs on.

    Attributes
    ----------
    pose_model : :class:`~zptlib.models.pose_deform.PoseDeformation` (never modified: TTT adapts a copy).
    shape_model : the :class:`~zptlib.models.shape.ShapeAutoDecoder` its codes come from.
    prior : the :class:`~zptlib.models.pose_prior.PosePrior`.
    shape_checkpoint : path of the shape checkpoint (part of the cache key).
    skeleton : ``"human"`` or ``"quadruped"``, the rig the modules are for.
    avatar : the source avatar (None: the average human; the average quadruped for quadrupeds).
    """

    pose_model: object = field(repr=False)
    shape_model: object = field(repr=False)
    prior: object = field(repr=False)
    shape_checkpoint: str
    skeleton: str = "human"
    avatar: object = field(default=None, repr=False)


@lru_cache(maxsize=4)
def load_models(pose_checkpoint: str | None = None, method: str = "ours", skeleton: str = "human") -> Models:
    """The pose module, the shape module it was trained with and the pose prior (cached).

    Parameters
    ----------
    pose_checkpoint : path of a pose-deformation checkpoint (default: the one of ``method``,
        :data:`METHODS`); its config names the shape checkpoint.
    method : a key of :data:`METHODS` (``"skinning"`` loads the committed modules: it still needs
        the pose prior and, for the parts, the shape module).
    skeleton : ``"human"`` or ``"quadruped"``: the quadruped modules
        (:func:`zptlib.core.quadruped.pose_checkpoint`; a missing one is an error naming the training
        commands), their prior and the average quadruped.
    """
    from zptlib.models.pose_deform import COMMITTED_CHECKPOINT, load_pose_deform
    from zptlib.models.pose_prior import load_pose_prior
    from zptlib.models.shape import load_shape_model

    if method not in METHODS:
        raise ValueError(f"method must be one of {tuple(METHODS)}, got {method!r}")
    if skeleton == "quadruped":
        return _load_quadruped_models(pose_checkpoint, method)
    if skeleton != "human":
        raise ValueError(
            f"skeleton must be 'human' or 'quadruped' here (detect 'auto' first), got {skeleton!r}"
        )
    file = METHODS[method] or COMMITTED_CHECKPOINT
    path = Path(pose_checkpoint) if pose_checkpoint else REPO_ROOT / "checkpoints" / file
    if not path.exists():
        raise ValueError(f"the {method!r} pose checkpoint is missing: {path}")
    pose_model, ck = load_pose_deform(path)
    shape_path = (REPO_ROOT / ck["config"]["shape_checkpoint"]).resolve()
    shape_model = load_shape_model(shape_path)[0]
    return Models(pose_model, shape_model, load_pose_prior(), str(shape_path))


def _load_quadruped_models(pose_checkpoint: str | None, method: str) -> Models:
    from zptlib.models.pose_deform import load_pose_deform
    from zptlib.core.quadruped import average_quadruped, pose_checkpoint as quadruped_checkpoint
    from zptlib.models.shape import load_shape_model

    if method not in QUADRUPED_METHODS:
        raise ValueError(f"method {method!r} has no quadruped module; use one of {QUADRUPED_METHODS}")
    path = quadruped_checkpoint(pose_checkpoint)
    pose_model, ck = load_pose_deform(path)
    shape_path = (REPO_ROOT / ck["config"]["shape_checkpoint"]).resolve()
    shape_model = load_shape_model(shape_path)[0]
    return Models(
        pose_model, shape_model, pose_model.pose_prior, str(shape_path), "quadruped", average_quadruped()
    )


def _source_avatar(models: Models):
    """The models' source avatar: the average human unless the models name another."""
    return models.avatar if models.avatar is not None else _avatar()


def detect_skeleton(target) -> str:
    """``"quadruped"`` if :func:`zptlib.pipeline.body_plan.detect_body_plan` calls the target mesh (a path, a
    mesh object or ``(vertices, faces)``) a quadruped, else ``"human"`` (bipeds and the unknown go
    the human way, whose input checks explain a refusal)."""
    from zptlib.pipeline.body_plan import detect_body_plan

    v, f = _read_target(target)[:2]
    return "quadruped" if detect_body_plan(v, f).kind == "quadruped" else "human"


def _read_target(target) -> tuple[np.ndarray, np.ndarray, list[str], tuple[str, str] | None]:
    """``(vertices, faces, notes, convention)`` of a target (the file format's frame, or None)."""
    from zptlib.io import meshio

    if isinstance(target, tuple) and len(target) == 2:
        v_in, f_in = (np.asarray(a) for a in target)
        meshio.check_geometry(np.asarray(v_in, dtype=np.float64), np.asarray(f_in), "mesh")
        return np.asarray(v_in, dtype=np.float64), np.asarray(f_in, dtype=np.int64), [], None
    loaded = meshio.load_mesh(target)
    return loaded.vertices, loaded.faces, list(loaded.notes), loaded.convention


def _axes_of(normalisation) -> tuple[str, str]:
    """``(up, forward)`` names of a :class:`~zptlib.io.meshio.Normalisation`."""
    return normalisation.up, normalisation.forward


def frame_from_evidence(
    config: TransferConfig, convention, detect, mirror=None
) -> tuple[TransferConfig, list[str]]:
    """Up and forward from the evidence, in order: the user's ``up`` / ``forward``, the file format's
    convention (glTF: +Y up, facing +Z), then the geometric detector; the convention is checked
    against the detector and a note says when they disagree.

    One check can overrule the convention: a character is mirror-symmetric about its left-right axis,
    so when the convention's forward axis is far more symmetric than its left-right axis
    (asymmetry under :data:`CONVENTION_MIRROR_SHARE` of it) the file was drawn facing sideways (a
    glTF exported facing +X), and the detector's forward is taken when it agrees on up and lies on
    the convention's left-right axis.

    Parameters
    ----------
    config : the settings (``"auto"`` axes are decided here).
    convention : ``(up, forward)`` of :attr:`zptlib.io.meshio.LoadedMesh.convention`, or None.
    detect : a callable returning the detector's ``(up, forward)`` names for the mesh.
    mirror : None, or a callable returning the ``(3,)`` mirror asymmetries of the file's x, y, z
        axes (:func:`zptlib.io.meshio.mirror_asymmetry`).

    Returns
    -------
    ``(config, notes)`` with the axes that the convention fixed.
    """
    if convention is None or (config.up != "auto" and config.forward != "auto"):
        return config, []
    up = config.up if config.up != "auto" else convention[0]
    forward = config.forward if config.forward != "auto" else convention[1]
    notes = []
    try:
        d_up, d_fw = detect()
    except ValueError:
        d_up, d_fw = None, None
    if config.forward == "auto" and mirror is not None and up[1] != forward[1]:
        asym = np.asarray(mirror(), dtype=np.float64)
        fw_ax = "xyz".index(forward[1])
        lr_ax = 3 - fw_ax - "xyz".index(up[1])
        if asym[fw_ax] < CONVENTION_MIRROR_SHARE * asym[lr_ax]:
            if d_up == up and d_fw is not None and d_fw[1] == "xyz"[lr_ax]:
                notes.append(
                    f"the file format says forward {forward}, but the character is mirror-symmetric about "
                    f"{forward[1]} (asymmetry {asym[fw_ax]:.2f} against {asym[lr_ax]:.2f} along "
                    f"{'xyz'[lr_ax]}): it faces {d_fw}, as the geometry says (--forward overrides)"
                )
                forward = d_fw
            else:
                notes.append(
                    f"the character is mirror-symmetric about the file's forward axis {forward[1]}: the file "
                    "may face sideways; pass --forward if the result faces the wrong way"
                )
    if (d_up, d_fw) != (up, forward) and d_up is not None:
        notes.append(
            f"the file format says up {up}, forward {forward}; the geometry suggests up {d_up}, forward "
            f"{d_fw}: the format's convention is used (--up / --forward override)"
        )
    return replace(config, up=up, forward=forward), notes


# --------------------------------------------------------------------------------------------------
# The character
# --------------------------------------------------------------------------------------------------


def estimate_root(vertices: np.ndarray, faces: np.ndarray, *, n: int = 20_000, seed: int = 0) -> np.ndarray:
    """Where the root joint of an unrigged canonical character stands: ``(x, z)`` metres.

    The median of surface samples in the :data:`ROOT_BAND` height band (legs and hips): robust to a
    tail, a cape, a sword or a big belly that pull the bounding-box centre away from the hips.

    Parameters
    ----------
    vertices : (V, 3) float canonical vertices (Y up, feet on y = 0).
    faces : (F, 3) int.

    Returns
    -------
    (2,) float64 the root's x and z.
    """
    from zptlib.core.sampling import sample_surface

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    s = sample_surface(v, f, n, seed=seed)
    p = np.asarray(s.points(v, f))
    h = float(v[:, 1].max() - v[:, 1].min())
    y = p[:, 1] - v[:, 1].min()
    band = (y > ROOT_BAND[0] * h) & (y < ROOT_BAND[1] * h)
    if band.sum() < 10:  # no surface in the band (a floating head?): fall back to all samples
        band = np.ones(len(p), dtype=bool)
    return np.median(p[band][:, [0, 2]], axis=0)


@dataclass
class BipedCheck:
    """Result of :func:`check_biped`: four cues of a standing biped in the canonical frame.

    Attributes
    ----------
    top_bottom : asymmetry in [0, 1] of the surface along up (a head is unlike two feet).
    foot_centre : share of the lowest 5 % of the surface within 3 % of the height of the legs'
        centre line (0 when two feet stand apart).
    head_offset : sideways distance of the top 10 % of the surface from the legs' centre, as a
        fraction of the height (a head is above the hips).
    head_forward : the same distance along forward (a horizontal body's head is in front of its legs).
    torso_depth : front-back extent of the :data:`TORSO_BAND` surface (1st to 99th percentile) as a
        fraction of the height (a horizontal body with a tail is deeper than tall).
    problems : why the mesh does not look like a biped (empty if it does).
    """

    top_bottom: float
    foot_centre: float
    head_offset: float
    head_forward: float = 0.0
    torso_depth: float = 0.0
    problems: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def is_biped(self) -> bool:
        """No problem found."""
        return not self.problems


def check_biped(mesh, *, raise_error: bool = True) -> BipedCheck:
    """Does a canonical mesh look like a standing biped character (T- or A-pose, feet apart)?

    The pose module moves a biped's 17 parts; a box, a ball or a quadruped gets a shape code and
    parts all the same, and a silent, meaningless result. Four cues, thresholds measured on 692
    bipeds and 8 non-characters (see the ``BIPED_*`` constants and docs/robustness.md):

    1. a top unlike the bottom (:data:`BIPED_MIN_TOP_BOTTOM`): rejects boxes, balls, rings;
    2. a gap between two feet (:data:`BIPED_MAX_FOOT_CENTRE`): one base (a pedestal, a trunk, or
       a long robe down to the floor); alone, only a warning (a wizard in a robe is a character),
       with another cue a problem;
    3. the top above the legs (:data:`BIPED_MAX_HEAD_OFFSET`, over the top bands of
       :data:`HEAD_BANDS`): rejects horizontal bodies, whose length the frame detection takes for
       the arm span (a quadruped's head is at one end);
    4. an upright torso (:data:`BIPED_MAX_TORSO_DEPTH`, :data:`BIPED_MAX_HEAD_FORWARD`): rejects a
       horizontal body on two legs with a tail (a dinosaur, a bird), whose head is ahead of its legs.

    Parameters
    ----------
    mesh : a :class:`PreparedCharacter`, a :class:`~zptlib.io.meshio.CanonicalMesh` or a
        ``(vertices (V, 3), faces (F, 3))`` pair in the canonical frame (Y up, X left-right).
    raise_error : raise when a cue fails (else return the result with its ``problems``).

    Returns
    -------
    :class:`BipedCheck`.

    Raises
    ------
    ValueError
        With ``raise_error``, naming the failed cues and the way to go on anyway
        (``TransferConfig(force_biped=True)``, ``--force-biped``).
    """
    from zptlib.io import meshio

    if isinstance(mesh, PreparedCharacter):
        v, f = mesh.canonical, mesh.faces
    elif isinstance(mesh, tuple):
        v, f = mesh
    else:
        v, f = mesh.vertices, mesh.faces
    v, f = np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)
    p = meshio.surface_samples(v, f)
    h = max(float(np.ptp(v[:, 1])), 1e-300)
    y = (p[:, 1] - v[:, 1].min()) / h
    legs = p[(y > ROOT_BAND[0]) & (y < ROOT_BAND[1])]
    centre = float(np.median((legs if len(legs) else p)[:, 0]))
    feet = p[y <= 0.05]
    # The top 10 % and the top 20 %: a head with ears, a hat or horns to one side (a rabbit's
    # ear) is off the legs in the first and not in the second; a horizontal body in both.
    offsets = [abs(float(np.median(p[y >= b][:, 0])) - centre) / h for b in HEAD_BANDS if (y >= b).any()]
    centre_z = float(np.median((legs if len(legs) else p)[:, 2]))
    ahead = [abs(float(np.median(p[y >= b][:, 2])) - centre_z) / h for b in HEAD_BANDS if (y >= b).any()]
    torso = p[(y > TORSO_BAND[0]) & (y < TORSO_BAND[1])][:, 2]
    check = BipedCheck(
        top_bottom=meshio.asymmetry(p, 1),
        foot_centre=float(np.mean(np.abs(feet[:, 0] - centre) < 0.03 * h)) if len(feet) else 1.0,
        head_offset=min(offsets) if offsets else 0.0,
        head_forward=min(ahead) if ahead else 0.0,
        torso_depth=float(np.ptp(np.quantile(torso, [0.01, 0.99]))) / h if len(torso) > 10 else 0.0,
    )
    if check.top_bottom < BIPED_MIN_TOP_BOTTOM:
        check.problems.append(
            f"its top is like its bottom (asymmetry {check.top_bottom:.2f} < {BIPED_MIN_TOP_BOTTOM}): "
            "a box, a ball or a ring?"
        )
    if check.head_offset > BIPED_MAX_HEAD_OFFSET:
        check.problems.append(
            f"its top is {check.head_offset:.2f} heights to the side of its legs, not above them: "
            "a horizontal body, a quadruped?"
        )
    if check.torso_depth > BIPED_MAX_TORSO_DEPTH or check.head_forward > BIPED_MAX_HEAD_FORWARD:
        check.problems.append(
            f"its body is horizontal: {check.torso_depth:.2f} heights deep at the torso (a standing "
            f"humanoid: under {BIPED_MAX_TORSO_DEPTH}) and its top {check.head_forward:.2f} heights ahead of "
            "its legs: a two-legged creature with a tail (a dinosaur, a bird)? The human modules cannot "
            "pose it; pass --skeleton quadruped if it stands on four legs"
        )
    if check.foot_centre > BIPED_MAX_FOOT_CENTRE:
        feet_msg = (
            f"no gap between two feet ({check.foot_centre:.0%} of its lowest surface is on the centre "
            "line): one base, a pedestal or a robe to the floor?"
        )
        # One base alone is also a long robe or dress: a character to pose, whose legs the robe hides.
        (check.problems if check.problems else check.warnings).append(feet_msg)
    if check.problems and raise_error:
        raise ValueError(
            "the mesh does not look like a standing biped character: " + "; ".join(check.problems)
            + "; pass --force-biped (TransferConfig(force_biped=True)) to pose it anyway"
        )  # fmt: skip
    return check


def shape_cache_dir() -> Path:
    """Where fitted shape codes are cached: ``$ZPT_CACHE`` or ``~/.cache/zpt-kit``, then ``shape_fits``."""
    root = os.environ.get("ZPT_CACHE") or Path.home() / ".cache" / "zpt-kit"
    return Path(root) / "shape_fits"


def _mesh_hash(vertices: np.ndarray, faces: np.ndarray, *extra: str) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(np.round(vertices, 6), dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    for e in extra:
        h.update(e.encode())
    return h.hexdigest()[:32]


def fit_cached(models: Models, v: np.ndarray, f: np.ndarray, seed: int, use_cache: bool):
    from zptlib.fitting.shape_fit import ShapeFit, fit_recipe, fit_shape_code

    key = _mesh_hash(v, f, models.shape_checkpoint, str(os.path.getmtime(models.shape_checkpoint)), str(seed),
                     fit_recipe(getattr(models.shape_model, "skeleton", "human")))  # fmt: skip
    path = shape_cache_dir() / f"{key}.pt"
    if use_cache and path.exists():
        try:
            d = torch.load(path, map_location="cpu", weights_only=True)
            fit = ShapeFit(code=d["code"], height=float(d["height"]), losses=[], iterations=int(d["iterations"]),
                           stopped=str(d["stopped"]), seconds=0.0, sample_seconds=0.0, local=d.get("local"))  # fmt: skip
            return fit, key, True
        except Exception:  # a corrupt cache entry is refitted, never trusted
            path.unlink(missing_ok=True)
    fit = fit_shape_code(models.shape_model, (v, f), seed=seed)
    if use_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        entry = {"code": fit.code, "height": fit.height, "iterations": fit.iterations, "stopped": fit.stopped}
        if fit.local is not None:
            entry["local"] = fit.local
        torch.save(entry, tmp)
        tmp.replace(path)  # atomic: a reader never sees half a file
    return fit, key, False


def prepare_character(target, *, config: TransferConfig = TransferConfig(), models: Models | None = None,
                      progress: bool = False) -> PreparedCharacter:  # fmt: skip
    """Read, normalise, fit and segment a target character (steps 1-3 of :func:`transfer`).

    Parameters
    ----------
    target : a path (OBJ, PLY, STL, OFF, GLB, GLTF), a ``trimesh`` mesh or scene, or a
        ``(vertices, faces)`` pair, in any scale, up axis and placement.
    config : :class:`TransferConfig` (``up``, ``forward``, ``units``, ``max_fit_faces``, ``seed``, ``cache``).
    models : :func:`load_models` (default: the committed checkpoints).

    Returns
    -------
    :class:`PreparedCharacter`.

    Raises
    ------
    ValueError
        Unreadable, empty or non-mesh input, no faces, NaN or infinite coordinates, a flat mesh
        (see :mod:`zptlib.io.meshio`), or a mesh that does not look like a biped character
        (:func:`check_biped`; ``config.force_biped`` poses it anyway, with a note).
    """
    from zptlib.io import meshio
    from zptlib.core.skeleton import HUMAN

    if models is None:
        sk = _skeleton_for(config, target)
        models = load_models() if sk == "human" else load_models(method=config.method, skeleton=sk)
    if models.skeleton == "quadruped":
        return _prepare_quadruped(target, config, models)
    notes: list[str] = []
    if isinstance(target, tuple) and len(target) == 2:
        v_in, f_in = (np.asarray(a) for a in target)
        meshio.check_geometry(np.asarray(v_in, dtype=np.float64), np.asarray(f_in), "mesh")
        v_in, f_in = np.asarray(v_in, dtype=np.float64), np.asarray(f_in, dtype=np.int64)
    else:
        loaded = meshio.load_mesh(target)
        v_in, f_in = loaded.vertices, loaded.faces
        notes += loaded.notes
        config, frame_notes = frame_from_evidence(
            config, loaded.convention,
            lambda: _axes_of(meshio.to_canonical(v_in, f_in).normalisation),
            lambda: meshio.mirror_asymmetry(v_in, f_in),
        )  # fmt: skip
        notes += frame_notes
    canon = meshio.to_canonical(v_in, f_in, up=config.up, forward=config.forward, units=config.units)
    notes += canon.notes
    # Before the shape fit, so a box or a quadruped is refused in a second, not after the fit.
    biped = check_biped(canon, raise_error=not config.force_biped)
    notes += [f"{w}: posed as a biped all the same" for w in biped.warnings]
    if biped.problems:
        notes.append(
            "does not look like a biped (" + "; ".join(biped.problems) + "): posed anyway (force_biped)"
        )
    root = estimate_root(canon.vertices, canon.faces, seed=config.seed)
    shift = np.array([-root[0], 0.0, -root[1]])
    norm = replace(canon.normalisation, translation=canon.normalisation.translation + shift)
    vc = canon.vertices + shift
    fit_mesh, fit, key, cached, parts = _fit_and_segment(models, vc, canon.faces, config)
    notes += fit_mesh.notes
    if cached:
        notes.append(f"shape code read from the cache ({key})")
    lift = None
    if config.rest_pose == "auto" and models.pose_model.config.part_source != "labels":
        from zptlib.pipeline.rest_pose import A_POSE_MIN_DEG, T_POSE_ARM_DEG, arm_angles

        angles = arm_angles(fit_mesh.vertices.astype(np.float32), parts)
        if np.isfinite(angles).all() and min(angles) >= A_POSE_MIN_DEG:  # not with a side without an arm
            lift = (angles[0] - T_POSE_ARM_DEG, angles[1] - T_POSE_ARM_DEG)
            vc = _raise_arms(models, vc, fit, lift, config, faces=canon.faces)
            fit_mesh, fit, key, cached, parts = _fit_and_segment(models, vc, canon.faces, config)
            notes.append(
                f"the arms hang {angles[0]:.0f} and {angles[1]:.0f} degrees below the horizontal (an "
                "A-pose rest): raised to the T-pose the method works from, by the pose module, before "
                "the fit (rest_pose='as-is' keeps the rest as it is)"
            )
    fv, ff = fit_mesh.vertices.astype(np.float32), fit_mesh.faces
    return PreparedCharacter(
        vertices=v_in, faces=f_in, canonical=vc.astype(np.float32), normalisation=norm, fit_vertices=fv,
        fit_faces=ff, vertex_map=fit_mesh.vertex_map, height=meshlib.height(vc), shape_fit=fit,
        parts=fit_mesh.scatter(parts), fit_parts=parts, part_names=HUMAN.part_names, mesh_hash=key,
        cached=cached, notes=notes, arm_lift=lift,
    )  # fmt: skip


def _fit_and_segment(models: Models, vc: np.ndarray, faces: np.ndarray, config: TransferConfig):
    """The fit mesh of canonical vertices, its (cached) shape fit and its predicted parts:
    ``(fit_mesh, fit, cache key, cached, parts)``."""
    from zptlib.io import meshio
    from zptlib.models.pose_deform import fuses_parts
    from zptlib.fitting.shape_fit import predict_parts

    fit_mesh = meshio.prepare_for_fit(vc, faces, config.max_fit_faces)
    fv, ff = fit_mesh.vertices.astype(np.float32), fit_mesh.faces
    fit, key, cached = fit_cached(models, fv, ff, config.seed, config.cache)
    # The pose module's blend weights, fused with P's, place the part borders better (predict_parts).
    fuse = models.pose_model if config.part_fusion and fuses_parts(models.pose_model) else None
    return fit_mesh, fit, key, cached, predict_parts(models.shape_model, (fv, ff), fit, fuse=fuse).labels


def _raise_arms(
    models: Models, vc: np.ndarray, fit, lift: tuple[float, float], config: TransferConfig, faces=None
) -> np.ndarray:
    """The canonical rest with its upper arms raised by ``lift`` degrees, by the pose module
    (:func:`zptlib.pipeline.rest_pose.raise_arms_pose` as a prior code, the character's own shape fit)."""
    from zptlib.models.pose_deform import deform
    from zptlib.pipeline.rest_pose import raise_arms_pose

    src = resolve_pose(posed_avatar(raise_arms_pose(*lift)), prior=models.prior, seed=config.seed)
    raised = deform(models.pose_model, vc.astype(np.float32), fit.code, src.codes[0], shape_model=models.shape_model,
                    local=fit.local, faces=faces, chunk=config.deform_chunk)  # fmt: skip
    return np.asarray(raised, dtype=np.float64)


def _skeleton_for(config: TransferConfig, target) -> str:
    return detect_skeleton(target) if config.skeleton == "auto" else config.skeleton


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / max(float(np.linalg.norm(v)), 1e-300)


def quadruped_canonical(vertices, faces, *, up: str = "auto", forward: str = "auto", seed: int = 0):
    """Rotate, scale and move an animal into the quadruped frame of docs/quadrupeds.md.

    Up and the head's direction are :func:`zptlib.pipeline.body_plan.detect_body_plan`'s (a mesh in any
    orientation; its signed file axis when within 5 degrees of one), or the file axes given; the scale makes the body length 1 m (nose to rump along
    the head direction, tail excluded: the tail is the average quadruped's, lent by nearest point,
    :func:`zptlib.models.baselines.quadruped_alignment`), whatever the file's units; the feet stand on
    y = 0, x = 0 is the middle of the left-right extent and z = 0 the middle of the body.

    Parameters
    ----------
    vertices : (V, 3) float in the file's frame and units; faces : (F, 3) int.
    up, forward : ``"auto"`` or the file axis (``"+z"``, ``"-y"``) pointing up / towards the head.
    seed : seeds the body-plan detection's samples.

    Returns
    -------
    :class:`~zptlib.io.meshio.CanonicalMesh` (``unit`` ``"rescaled"``: body length 1 m).

    Raises
    ------
    ValueError
        With an ``"auto"`` axis, a mesh the body-plan check does not call a quadruped (its reasons
        named; pass ``up`` and ``forward`` to pose it anyway).
    """
    from zptlib.io import meshio
    from zptlib.models.baselines import quadruped_alignment
    from zptlib.pipeline.body_plan import detect_body_plan
    from zptlib.core.quadruped import average_quadruped

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    meshio.check_geometry(v, f, "mesh")
    f = f.astype(np.int64)
    notes: list[str] = []
    axes = {}
    for name, arg in (("up", up), ("forward", forward)):
        if arg != "auto":
            ax, sign = meshio.parse_axis(arg, name)
            axes[name] = np.eye(3)[ax] * sign
    if len(axes) < 2:
        plan = detect_body_plan(v, f, seed=seed)
        if plan.kind != "quadruped":
            raise ValueError(
                f"the mesh does not look like a standing quadruped (body plan: {plan.kind}; "
                + "; ".join(plan.reasons) + "): pass --up and --forward (up=, forward=) to pose it anyway"
            )  # fmt: skip
        notes.append(f"body plan: quadruped (confidence {plan.confidence:.2f})")
        # A detected direction within a few degrees of a file axis is that axis (files are drawn
        # on their axes; the resting hull facet of rounded feet tilts by a degree or two).
        for key, vec, ax in (("up", plan.up, plan.up_axis), ("forward", plan.forward, plan.forward_axis)):
            if ax is not None:
                k, sign = meshio.parse_axis(ax, key)
                vec = np.eye(3)[k] * sign
            axes.setdefault(key, vec)
    up_dir = _unit(axes["up"])
    fw_dir = _unit(axes["forward"] - np.dot(axes["forward"], up_dir) * up_dir)
    if not np.isfinite(fw_dir).all() or np.linalg.norm(fw_dir) < 0.5:
        raise ValueError(f"up {up!r} and forward {forward!r} lie on the same axis")
    rot = np.stack([np.cross(up_dir, fw_dir), up_dir, fw_dir])
    q = v @ rot.T
    align = quadruped_alignment(q - [0.0, q[:, 1].min(), 0.0], average_quadruped())
    scale = 1.0 / align.character_length
    q = scale * q
    lo, hi = q.min(0), q.max(0)
    t = np.array([-(lo[0] + hi[0]) / 2, -lo[1], -scale * align.character_centre[2]])

    def name(d):
        k = int(np.argmax(np.abs(d)))
        return (
            meshio.axis_name(k, d[k]) if abs(d[k]) > 0.9996 else "(" + ", ".join(f"{x:.3f}" for x in d) + ")"
        )

    reason = f"body length {align.character_length:.4g} file units scaled to 1 m (the quadruped frame)"
    norm = meshio.Normalisation(scale, rot, t, name(up_dir), name(fw_dir), "rescaled", reason)
    notes.insert(0, f"up {norm.up}, forward (head) {norm.forward}, {reason}")
    return meshio.CanonicalMesh(q + t, f, norm, notes)


def _prepare_quadruped(target, config: TransferConfig, models: Models) -> PreparedCharacter:
    """:func:`prepare_character` for an animal: the quadruped frame, the quadruped shape module's
    code and parts (refined by the registered average quadruped, not the average human); the root is
    the frame's origin (the middle of the body)."""
    from zptlib.io import meshio
    from zptlib.fitting.shape_fit import quadruped_parts
    from zptlib.core.skeleton import QUADRUPED

    v_in, f_in, notes, convention = _read_target(target)
    config, frame_notes = frame_from_evidence(
        config, convention,
        lambda: _axes_of(quadruped_canonical(v_in, f_in, seed=config.seed).normalisation),
        lambda: meshio.mirror_asymmetry(v_in, f_in),
    )  # fmt: skip
    notes += frame_notes
    if config.units != "auto":
        notes.append("units ignored: a quadruped is scaled to a 1 m body length")
    canon = quadruped_canonical(v_in, f_in, up=config.up, forward=config.forward, seed=config.seed)
    notes += canon.notes
    vc = canon.vertices
    fit_mesh = meshio.prepare_for_fit(vc, canon.faces, config.max_fit_faces)
    notes += fit_mesh.notes
    fv, ff = fit_mesh.vertices.astype(np.float32), fit_mesh.faces
    fit, key, cached = fit_cached(models, fv, ff, config.seed, config.cache)
    if cached:
        notes.append(f"shape code read from the cache ({key})")
    parts = quadruped_parts(models.shape_model, (fv, ff), fit, reference=models.avatar)
    return PreparedCharacter(
        vertices=v_in, faces=f_in, canonical=vc.astype(np.float32), normalisation=canon.normalisation,
        fit_vertices=fv, fit_faces=ff, vertex_map=fit_mesh.vertex_map, height=meshlib.height(vc), shape_fit=fit,
        parts=fit_mesh.scatter(parts), fit_parts=parts, part_names=QUADRUPED.part_names, mesh_hash=key,
        cached=cached, notes=notes,
    )  # fmt: skip


# --------------------------------------------------------------------------------------------------
# The pose
# --------------------------------------------------------------------------------------------------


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
def _avatar():
    from zptlib.core.body import average_human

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


def list_motions() -> list[tuple[str, int]]:
    """The built-in motion clips: ``(name, frames)`` each, in clip order."""
    return [(m.name, len(m.poses)) for m in _motions_on_disk()]


def posed_avatar(poses: np.ndarray) -> np.ndarray:
    """The source avatar (:func:`zptlib.core.body.average_human`) posed by its skeleton: poses
    ``(J, 3)`` or ``(T, J, 3)`` float axis-angles -> ``(T, Vs, 3)`` float32 vertices, a pose source
    :func:`resolve_pose` takes."""
    from zptlib.core.pose import pose_character

    with torch.no_grad():
        return pose_character(_avatar(), poses).vertices.numpy().astype(np.float32)


def resolve_pose(pose, *, frames=None, prior=None, iterations: int = 100, seed: int = 0) -> SourcePose:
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

    Returns
    -------
    :class:`SourcePose`.
    """
    from zptlib.fitting.pose_fit import fit_pose_code
    from zptlib.models.pose_prior import load_pose_prior

    prior = prior or load_pose_prior()
    if getattr(prior.cfg, "skeleton", "human") == "quadruped":
        return _resolve_quadruped_pose(pose, frames, prior, iterations, seed)
    d = prior.cfg.latent_dim
    avatar = _avatar()
    if isinstance(pose, (str, Path)) and str(pose).lower().endswith(".bvh"):
        from zptlib.io.bvh import canonical_positions, canonical_rotations, read_bvh, rest_positions

        bvh = read_bvh(pose)
        # Each bone turned from the file's own rest (its OFFSET chain), as animators retarget.
        joints = Joints(canonical_positions(bvh), tuple(bvh.names), name_map="auto", fps=bvh.fps,
                        rest=rest_positions(bvh), rotations=canonical_rotations(bvh))  # fmt: skip
        out = resolve_pose(joints, frames=frames, prior=prior, iterations=iterations, seed=seed)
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
        fit = fit_pose_code(joints, posed, model=prior, avatar=avatar, iterations=iterations, seed=seed)
        transl = np.asarray(motion.transl, dtype=np.float32)[idx]
        return SourcePose(fit.codes, poses, transl, posed, "motion", float(getattr(motion, "fps", 30.0)),
                          {"vertex cm": fit.mpve_cm}, motion.name)  # fmt: skip
    if isinstance(pose, Joints):
        from zptlib.fitting.pose_fit import fit_bone_directions

        pos = np.asarray(pose.positions, dtype=np.float64)
        pos = pos[None] if pos.ndim == 2 else pos
        idx = _frames(len(pos), frames)
        transl = _joint_root_motion(pos[idx], pose, avatar)
        if pose.rest is not None:
            rot = None
            if pose.rotations is not None:
                rot = np.asarray(pose.rotations, dtype=np.float64)
                rot = (rot[None] if rot.ndim == 3 else rot)[idx]
            return _rest_relative_pose(pos[idx], pose, prior, avatar, transl, seed, rot)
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
        fit = fit_pose_code(None, arr, model=prior, avatar=avatar, iterations=iterations, seed=seed)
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
    from zptlib.fitting.pose_fit import fit_bone_directions, rest_relative_error, rest_relative_rotations
    from zptlib.core.skeleton import HUMAN

    rest = np.asarray(pose.rest, dtype=np.float64)
    if rest.shape != (len(pose.names), 3) or not np.isfinite(rest).all():
        raise ValueError(f"Joints.rest must be ({len(pose.names)}, 3) finite positions, got {rest.shape}")
    g = rest_relative_rotations(pos, rest, pose.names, pose.name_map, avatar=avatar, rotations=rotations,
                                rotation_names=pose.rotation_names)  # fmt: skip
    poses = lbs.global_to_local(g, HUMAN.parents)
    with torch.no_grad():
        rot = lbs.axis_angle_to_matrix(torch.as_tensor(poses))
        rest_j = torch.as_tensor(np.asarray(avatar.joints), dtype=torch.float32)
        joints = lbs.joint_chain(rot, rest_j, HUMAN.parents)[0].numpy()
    body = posed_avatar(poses)
    bf = fit_bone_directions(joints, HUMAN.joint_names, model=prior, avatar=avatar, seed=seed, progress=False)
    seated = None
    if rotations is not None and pose.rotation_names is not None:
        from zptlib.core.skeleton import resolve_joint_names

        own = set(resolve_joint_names(list(pose.names), pose.name_map).joint_index.tolist())
        seated = set(resolve_joint_names(list(pose.rotation_names), pose.name_map).joint_index.tolist()) - own
    err = rest_relative_error(pos, rest, pose.names, pose.name_map, g, seated)
    # A bone the source stretches (a translation channel on its child: a rig that slides its legs)
    # changes direction without a turn; its error is the source's, so it is counted apart.
    stretched = _stretched_bones(pos, rest, pose.names, pose.name_map)
    rigid = err[~stretched] if (~stretched).any() else np.zeros(1)
    fit_error = {"bone deg": float(rigid.mean()), "bone deg p95": float(np.percentile(rigid, 95)),
                 "bone deg (code)": float(np.mean(bf.direction_error_deg)),
                 "stretched bones %": 100.0 * float(stretched.mean())}  # fmt: skip
    return SourcePose(np.asarray(bf.codes, np.float32), poses, transl, body, "joints", pose.fps, fit_error,
                      rest_relative=True)  # fmt: skip


def _stretched_bones(pos, rest, names, name_map) -> np.ndarray:
    """(B, nbones) bool: bones whose length differs from their rest length by more than
    :data:`STRETCH_SHARE` (the bones of :func:`zptlib.fitting.pose_fit.rest_relative_error`)."""
    from zptlib.fitting.pose_fit import target_bones

    posed_vec, _, _, _ = target_bones(pos, names, name_map)
    rest_vec, _, _, _ = target_bones(np.asarray(rest, dtype=np.float64)[None], names, name_map)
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


def _resolve_quadruped_pose(pose, frames, prior, iterations: int, seed: int) -> SourcePose:
    """:func:`resolve_pose` with a quadruped prior: a hippo test clip's name, quadruped pose codes or
    the average quadruped posed (``(Vs, 3)`` / ``(T, Vs, 3)``); no BVH or joints (no animal rig maps)."""
    from zptlib.core.pose import FPS, pose_character
    from zptlib.fitting.pose_fit import fit_pose_code
    from zptlib.core.quadruped import CLIPS, average_quadruped, body_length, clip_poses

    avatar = average_quadruped()
    d, nv = prior.cfg.latent_dim, avatar.num_vertices
    cm = 100.0 / body_length(avatar)
    if isinstance(pose, (Joints, Path)) or (isinstance(pose, str) and pose.lower().endswith(".bvh")):
        raise ValueError(
            f"a quadruped is posed by a quadruped clip {CLIPS}, quadruped pose codes ({d},) / (T, {d}) or the "
            f"average quadruped posed ({nv}, 3) / (T, {nv}, 3); BVH files and joints are human skeletons"
        )
    if isinstance(pose, str):
        all_poses = clip_poses(pose)  # names the clips when unknown
        poses = all_poses[_frames(len(all_poses), frames)]
        with torch.no_grad():
            posed = pose_character(avatar, poses)
        verts = posed.vertices.numpy().astype(np.float32)
        fit = fit_pose_code(
            posed.joints.numpy(), verts, model=prior, avatar=avatar, iterations=iterations, seed=seed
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
        fit = fit_pose_code(None, arr, model=prior, avatar=avatar, iterations=iterations, seed=seed)
        transl = np.asarray(fit.transl, dtype=np.float32)
        return SourcePose(fit.codes, fit.poses, transl, arr - transl[:, None], "avatar mesh", 30.0,
                          {"vertex cm": float(np.mean(fit.vertex_error)) * cm})  # fmt: skip
    raise ValueError(
        f"cannot read a quadruped pose from an array of shape {arr.shape}: give a ({d},) or (T, {d}) pose code, "
        f"a ({nv}, 3) or (T, {nv}, 3) posed average quadruped or a clip name {CLIPS}"
    )


def _joint_root_motion(pos: np.ndarray, joints: Joints, avatar) -> np.ndarray:
    """Root translation of a joint clip in the avatar's metres: the pelvis's displacement from the
    first frame, scaled by the avatar's leg length over the skeleton's (proportions differ)."""
    from zptlib.core.skeleton import HUMAN, resolve_joint_names

    match = resolve_joint_names(joints.names, joints.name_map)
    col = dict(zip(match.joint_names(), match.source_index.tolist()))
    pelvis = pos[:, col["pelvis"]]
    scale = 1.0
    leg = [n for n in ("upperleg.L", "lowerleg.L", "foot.L") if n in col]
    if len(leg) >= 2:
        theirs = sum(np.linalg.norm(pos[0, col[a]] - pos[0, col[b]]) for a, b in zip(leg, leg[1:]))
        aj = avatar.joints
        ours = sum(np.linalg.norm(aj[HUMAN.joint_names.index(a)] - aj[HUMAN.joint_names.index(b)])
                   for a, b in zip(leg, leg[1:]))  # fmt: skip
        scale = ours / max(theirs, 1e-9)
    return ((pelvis - pelvis[:1]) * scale).astype(np.float32)


# --------------------------------------------------------------------------------------------------
# Root motion
# --------------------------------------------------------------------------------------------------


def _hip_height(vertices: np.ndarray, parts: np.ndarray) -> float | None:
    """Height of the hips: the 90th percentile of the thigh vertices' heights above the feet."""
    from zptlib.core.skeleton import HUMAN

    thighs = np.isin(parts, [HUMAN.part_index("thigh.L"), HUMAN.part_index("thigh.R")])
    if thighs.sum() < 20:
        return None
    return float(np.percentile(vertices[thighs, 1], 90) - vertices[:, 1].min())


def leg_scale(vertices: np.ndarray, parts: np.ndarray) -> float:
    """How much shorter or longer the character's legs are than the source avatar's.

    Root motion is walked by the legs: a chibi with legs a quarter of its height makes shorter
    strides and drops less when it crouches than its height says. The ratio of hip heights (from
    the predicted parts here, the rig's parts on the avatar) scales it; without thighs in the
    prediction, the ratio of heights.

    Parameters
    ----------
    vertices : (V, 3) float canonical rest vertices of the character.
    parts : (V,) int its predicted parts.

    Returns
    -------
    float, > 0.
    """
    a = _avatar()
    mine = _hip_height(np.asarray(vertices), np.asarray(parts))
    theirs = _hip_height(a.vertices, a.part_labels())
    if mine is None or theirs is None or mine <= 0:
        return meshlib.height(vertices) / meshlib.height(a.vertices)
    return mine / theirs


def root_motion(posed: np.ndarray, source: SourcePose, scale: float) -> np.ndarray:
    """Per-frame translation that walks the posed character with the source and keeps it grounded.

    Horizontally: the source's root displacement from the first frame, times ``scale``
    (:func:`leg_scale`). Vertically: the character's lowest point is put at ``scale`` times the
    source avatar's lowest point in the same frame (its feet on the floor stay on the floor, a jump
    leaves it), so the character neither sinks nor floats whatever its proportions. Sources without
    a known floor (pose codes, joint positions, BVH) take the clip's lowest frame as touching the
    floor, and the lowest point's rises under :data:`CONTACT_BAND` as contact (foot roll of the
    avatar fitted by bone directions varies its lowest point by ~5 cm over a walk).

    Parameters
    ----------
    posed : (T, V, 3) float canonical posed vertices at zero root translation.
    source : the :class:`SourcePose` (its ``transl`` and ``avatar_posed``).
    scale : leg-length ratio character / avatar.

    Returns
    -------
    (T, 3) float32 translations to add.
    """
    tr = np.asarray(source.transl, dtype=np.float64)
    avatar_low = source.avatar_posed[..., 1].min(axis=1) + tr[:, 1]
    if source.kind not in ("motion", "avatar mesh"):
        # No floor is known: the clip's lowest frame stands on it, and rises of the lowest point
        # smaller than the contact band are foot roll of a fitted avatar, not flight.
        band = CONTACT_BAND * meshlib.height(_avatar().vertices)
        avatar_low = np.maximum(avatar_low - avatar_low.min() - band, 0.0)
    out = np.zeros((len(posed), 3))
    out[:, [0, 2]] = scale * (tr[:, [0, 2]] - tr[:1, [0, 2]])
    out[:, 1] = scale * avatar_low - np.asarray(posed)[..., 1].min(axis=1)
    return out.astype(np.float32)


# --------------------------------------------------------------------------------------------------
# Transfer
# --------------------------------------------------------------------------------------------------


def _driving_code(models: Models, seed: int):
    """The source avatar's shape fit with the shape module the pose module reads (once per process)."""
    key = (models.shape_checkpoint, seed)
    hit = _DRIVING_CODES.get(key)
    if hit is None:
        from zptlib.fitting.shape_fit import fit_shape_code

        a = _source_avatar(models)
        hit = _DRIVING_CODES[key] = fit_shape_code(models.shape_model, a, seed=seed)
    return hit


_DRIVING_CODES: dict = {}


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

    from zptlib.fitting.ttt import FittedCharacter, PoseBatching, pose_with_ttt

    t0 = time.perf_counter()
    if skeleton is not None:
        config = replace(config, skeleton=skeleton)
    if models is None:
        sk = config.skeleton
        if sk == "auto":
            q = character is not None and "tail" in character.part_names
            sk = ("quadruped" if q else "human") if character is not None else detect_skeleton(target)
        models = load_models(method=config.method, skeleton=sk)
    timings: dict[str, float] = {}
    if character is None:
        prep_config = replace(config, rest_pose=effective_rest_pose(config, pose))
        character = prepare_character(target, config=prep_config, models=models, progress=progress)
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

        rig = skinning_transfer((character.canonical, character.faces), reference=models.avatar)
        for i in range(0, T, 64):
            out[i : i + 64] = rig.pose(src.poses[i : i + 64])
        t_def = time.perf_counter() - t
    else:
        drive = None
        if ttt:
            a, d = _source_avatar(models), _driving_code(models, config.seed)
            drive = DrivingPair(a.vertices, src.avatar_posed, d.code, d.local)
        fitted = FittedCharacter(
            character.fit_vertices, character.fit_faces, fit.code, fit.local, h, character.fit_parts,
            output=(character.canonical, character.faces, labels),
        )  # fmt: skip
        bar = tqdm(total=T, desc="posing", unit="frame", disable=not progress or T < 2, leave=False)
        use_rotations = config.source_rotations and models.pose_model.config.kinematic
        posed = pose_with_ttt(
            models.pose_model, fitted, src.codes, drive, config=config.ttt_config if ttt else None,
            shape_model=models.shape_model, poses=src.poses if use_rotations else None,
            batching=PoseBatching(batch=config.ttt_batch, deform_chunk=config.deform_chunk),
            on_batch=lambda done, total: bar.update(done - bar.n),
        )  # fmt: skip
        bar.close()
        out, histories = posed.vertices, posed.histories
        t_ttt, t_def = posed.ttt_seconds, posed.deform_seconds
    timings["ttt"], timings["deform"] = t_ttt, t_def

    if config.root_motion and models.skeleton == "quadruped":
        out[..., 1] -= out[..., 1].min(axis=1, keepdims=True)  # no travel stored: keep it on the floor
    elif config.root_motion:
        out += root_motion(out, src, leg_scale(character.canonical, character.parts))[:, None, :]
    user = character.normalisation.invert(out)
    timings["total"] = time.perf_counter() - t0
    return TransferResult(
        user, character.faces, out, character, src, histories, timings, list(character.notes)
    )
