"""The pipeline's settings and values: :class:`TransferConfig` (what :func:`~zptlib.pipeline.transfer.transfer`
runs: the method, TTT, the frame, the rest pose, the skeleton), the methods it can run, and the values the
steps hand on: :class:`SourcePose` (the poses), :class:`PreparedCharacter` (the fitted character) and
:class:`TransferResult`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from zptlib.fitting.ttt import TTTConfig
from zptlib.models.pose_deform import COMMITTED_CHECKPOINTS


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
SKELETONS = ("human", "quadruped", "creature", "auto")


#: The methods with quadruped modules (no paper-recipe module is trained on animals; the part-level
#: network is Tab. 3's, ``checkpoints/part_level_quadruped_stylized.pt``).
QUADRUPED_METHODS = ("ours", "skinning", "part-level")


#: The methods with creature modules (issue (W)): the quadrupeds' (``checkpoints/part_level_creature.pt``).
CREATURE_METHODS = ("ours", "skinning", "part-level")


#: The methods each skeleton has modules for (:class:`zptlib.pipeline.skeletons.SkeletonPlan.methods`).
SKELETON_METHODS = {"human": tuple(METHODS), "quadruped": QUADRUPED_METHODS, "creature": CREATURE_METHODS}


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
        known = SKELETON_METHODS.get(self.skeleton, tuple(METHODS))
        if self.method not in known:
            raise ValueError(f"method {self.method!r} has no {self.skeleton} module; use one of {known}")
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
        ``"stretched bones %"`` the share it does, ``"bone deg (code)"`` the pose code's; for an animal rig's
        joints ``"vertex cm (code)"``, the quadruped code's vertex error in cm of a 1 m body length).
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
    skeleton : the name of the skeleton it was prepared for (:data:`zptlib.pipeline.skeletons.PLANS`).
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
    skeleton: str = "human"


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
