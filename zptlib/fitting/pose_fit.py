"""Fitting pose codes: the pose code of the prior whose decoded pose best explains target geometry.

The paper turns every test-motion frame into a pose code by fitting (supplementary, "Pose code
extraction": joints L2 plus a Chamfer term, optimised in VPoser's latent space). Here the target
is the source avatar itself, as joints or as a posed mesh, so correspondences are known and the
Chamfer term becomes a per-vertex L2 (:func:`fit_pose_code`); the warm start is the encoder applied
to a geometric guess of the pose (:func:`initial_pose`). For the joints of any other biped skeleton
(other names, proportions and scale, only some joints), :func:`fit_bone_directions` matches bone
directions instead of positions. The prior is :mod:`zptlib.models.pose_prior`;
all kinematics come from :mod:`zptlib.core.lbs`.

The skeleton is the prior's (``PosePrior.skeleton``): :func:`fit_pose_code` fits a quadruped
prior's codes on the quadruped avatar (the generator's ``average_quadruped()``, saved as
``data/average_quadruped.npz`` by its ``--avatar`` command, ``docs/quadrupeds.md``; pass it, or its
path, as ``avatar``) exactly as the human prior's on the average human. :func:`fit_bone_directions` reads
biped joint names and stays human-only.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np
import torch

from zptlib.core import lbs
from zptlib.models.pose_prior import PosePrior, load_pose_prior
from zptlib.core.kinematics import global_rotations, kabsch, resolve_avatar, swing
from zptlib.core.skeleton import HUMAN, Skeleton, resolve_joint_names


@dataclass
class PoseFit:
    """Result of :func:`fit_pose_code`.

    Attributes
    ----------
    codes : (B, latent_dim) float32 fitted pose codes.
    poses : (B, J, 3) float32 decoded axis-angle poses (J: the prior's joints, 21 for the human).
    transl : (B, 3) float32 root translations.
    joint_error : (B,) float32 mean per-joint position error, metres.
    vertex_error : (B,) float32 mean per-vertex error, metres (NaN when no vertex target).
    iterations : optimiser steps taken.
    measured_poses : (B, J, 3) float32 axis-angle joint rotations read off a target mesh by
        inverting the avatar's LBS (:func:`zptlib.core.lbs.transforms_from_vertices`): the pose itself,
        which ``poses`` (the decoding of 32 numbers) only approximates; None for joint targets
        (joints leave the twists unknown). A kinematic pose module can move its joints by them
        (``zptlib.models.deform_mesh.deform(..., poses=)``).
    """

    codes: np.ndarray
    poses: np.ndarray
    transl: np.ndarray
    joint_error: np.ndarray
    vertex_error: np.ndarray
    iterations: int
    measured_poses: np.ndarray | None = None

    @property
    def mpjpe_cm(self) -> float:
        """Mean per-joint error over all frames, centimetres."""
        return float(self.joint_error.mean() * 100)

    @property
    def mpve_cm(self) -> float:
        """Mean per-vertex error over all frames, centimetres (NaN without a vertex target)."""
        return float(self.vertex_error.mean() * 100)


def _minimise(objective, z: torch.Tensor, lr: float, iterations: int, desc: str, progress: bool) -> None:
    """Adam on the codes ``z`` in place, the learning rate cosine-decayed to ``lr / 20``; ``objective(z)``
    gives one loss per code (summed: the codes do not interact)."""
    from tqdm.auto import tqdm

    opt = torch.optim.Adam([z], lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max(iterations, 1), eta_min=lr / 20)
    for _ in tqdm(range(iterations), desc=desc, disable=not progress, leave=False):
        opt.zero_grad(set_to_none=True)
        objective(z).sum().backward()
        opt.step()
        sched.step()


@contextlib.contextmanager
def _single_thread():
    """Run torch on one thread inside the block: the fit is hundreds of small batched ops, where
    intra-op threads only add synchronisation (measured 6x slower with 2 threads on a busy CPU)."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(n)


def _check_points(x, name: str, n: int | None) -> np.ndarray:
    x = np.asarray(x, dtype=np.float32)
    if x.ndim == 2:
        x = x[None]
    if x.ndim != 3 or x.shape[-1] != 3 or (n is not None and x.shape[1] != n):
        want = f"(B, {n if n is not None else 'N'}, 3)"
        raise ValueError(f"{name} must be {want}, got {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError(f"{name} contains NaN or infinite values")
    return x


@dataclass(frozen=True)
class PoseCodeFitConfig:
    """Settings of :func:`fit_pose_code` (the terms of its loss are in its docstring).

    Attributes
    ----------
    iterations, lr : Adam steps and step size on the codes (cosine decay to ``lr / 20``).
    marker_radius : ``r`` in metres (0 disables the rotation term).
    vertex_weight : ``w_v`` (0 disables the vertex term).
    n_vertex_samples : vertices per step in the vertex term (0 = all).
    code_weight : ``w_z`` (m^2 per unit code^2), keeps codes in the prior's typical set.
    restarts : starts per frame (1 = the geometric warm start only).
    """

    iterations: int = 100
    lr: float = 0.05
    marker_radius: float = 0.1
    vertex_weight: float = 1.0
    n_vertex_samples: int = 256
    code_weight: float = 1e-4
    restarts: int = 1


@dataclass(frozen=True)
class BoneFitConfig:
    """Settings of :func:`fit_bone_directions`.

    Attributes
    ----------
    iterations, lr : Adam steps and step size on the codes (cosine decay to ``lr / 20``).
    code_weight : ``w_z``, keeps codes in the prior's typical set (1 - cos of 1 degree is 1.5e-4).
    restarts : starts per frame (1 = the geometric warm start; then the zero code, then random).
    """

    iterations: int = 60
    lr: float = 0.05
    code_weight: float = 1e-5
    restarts: int = 1


def fit_pose_code(
    target_joints=None,
    target_vertices=None,
    *,
    model: PosePrior | None = None,
    avatar=None,
    config: PoseCodeFitConfig = PoseCodeFitConfig(),
    seed: int = 0,
    progress: bool = False,
) -> PoseFit:
    """Fit pose codes so that the avatar posed by ``decode(code)`` matches target geometry.

    The paper's fitting (supplementary, "Pose code extraction": joints L2 plus a Chamfer term,
    optimised in the prior's latent space) with known correspondences -- the target is the source
    avatar itself, as joints or as a posed mesh, so the Chamfer term becomes a per-vertex L2::

        min_z  mean_j ||J_j(z) - J*_j||^2 + (r^2 / 3) mean_j ||R_j(z) - R*_j||_F^2
               + w_v mean_v ||V_v(z) - V*_v||^2 + w_z ||z||^2 / d

    ``J`` are joint positions, ``R`` global bone rotations and ``V`` vertices of the avatar posed by
    the decoded pose. The rotation ("virtual marker") term needs a mesh: ``R*`` are the bone
    rotations recovered by inverting LBS (:func:`zptlib.core.lbs.transforms_from_vertices`), which fix the
    twists and leaf rotations (head, wrists, feet) that joints cannot see, at the cost of a joint
    term (markers at distance ``r`` on three bone axes); the vertex term runs
    on ``n_vertex_samples`` fixed random vertices per step (all vertices for the reported error).

    All frames (and restarts) are one batch for Adam. The codes start at
    ``encode(initial_pose(target))`` -- the encoder applied to a geometric guess of the pose
    (see :func:`initial_pose`) -- which is already close, so ~100 steps suffice;
    with ``restarts > 1`` the zero code (the mean pose) and random codes are tried too and the best
    start per frame is kept. The root translation is exact from the target's root joint (the root
    is not moved by its own rotation) and is not optimised.

    Parameters
    ----------
    target_joints : (B, J, 3) posed joint positions, metres, J the prior's joints (optional if
        ``target_vertices``: then they are recovered from the rigid bone regions of the mesh).
    target_vertices : (B, V, 3) posed vertices of ``avatar`` (same topology), optional.
    model : the prior (default: the committed human checkpoint); its skeleton is the fit's.
    avatar : the Character being posed, on the prior's skeleton, or the path of its ``.npz``
        (:meth:`~zptlib.core.character.Character.save`). Default: ``average_human()`` for the human prior;
        a quadruped prior needs its avatar when a mesh is given (``data/average_quadruped.npz``), and
        without one poses the prior's own rest joints.
    config : :class:`PoseCodeFitConfig` (steps, rate, ``r``, ``w_v``, vertex samples, ``w_z``, restarts).
    seed : seed of the random restarts and of the vertex subset.
    progress : show a tqdm bar.

    Returns
    -------
    :class:`PoseFit`.
    """
    with _single_thread():
        c = config
        return _fit_pose_code(
            target_joints, target_vertices, model, avatar, c.iterations, c.lr, c.marker_radius,
            c.vertex_weight, c.n_vertex_samples, c.code_weight, c.restarts, seed, progress,
        )  # fmt: skip


def _fit_pose_code(
    target_joints, target_vertices, model, avatar, iterations, lr, marker_radius,
    vertex_weight, n_vertex_samples, code_weight, restarts, seed, progress,
) -> PoseFit:  # fmt: skip
    if target_joints is None and target_vertices is None:
        raise ValueError("give target_joints and/or target_vertices")
    if iterations < 0 or restarts < 1:
        raise ValueError(f"iterations must be >= 0 and restarts >= 1, got {iterations}, {restarts}")
    model = model if model is not None else load_pose_prior()
    skel = model.skeleton
    avatar = resolve_avatar(avatar, skel, needed=target_vertices is not None)
    rest_j = avatar.joints if avatar is not None else model.rest_joints.numpy()
    J, parents = skel.num_joints, skel.parents
    tv = None
    if target_vertices is not None:
        tv = _check_points(target_vertices, "target_vertices", avatar.num_vertices)
    tj = _check_points(target_joints, "target_joints", J) if target_joints is not None else None
    if tj is not None and tv is not None and len(tj) != len(tv):
        raise ValueError(f"target_joints and target_vertices disagree on B: {len(tj)} vs {len(tv)}")
    if tj is None:
        A = lbs.transforms_from_vertices(tv, avatar)
        tj = np.einsum("bjik,jk->bji", A, np.concatenate([rest_j, np.ones((J, 1))], 1)).astype(np.float32)
    B = len(tj)

    Rg = global_rotations(tj, rest_j, tv, avatar, parents)
    with torch.no_grad():
        z_geo = model.encode(torch.as_tensor(lbs.global_to_local(Rg, parents)))
    g = torch.Generator().manual_seed(int(seed))
    starts = [z_geo] + ([torch.zeros_like(z_geo)] if restarts > 1 else [])
    starts += [0.7 * torch.randn(z_geo.shape, generator=g) for _ in range(restarts - 2)]
    R = len(starts)
    z = torch.cat(starts).clone().requires_grad_(True)
    t = torch.as_tensor(tj[:, 0] - rest_j[0]).repeat(R, 1)
    joints0 = torch.as_tensor(rest_j)
    tj_t = torch.as_tensor(tj).repeat(R, 1, 1)
    use_markers = tv is not None and marker_radius > 0
    use_verts = tv is not None and vertex_weight > 0
    if use_markers:
        Rg_t = torch.as_tensor(Rg, dtype=torch.float32).repeat(R, 1, 1, 1)
    if tv is not None:
        n_all = avatar.num_vertices
        if n_vertex_samples and n_vertex_samples < n_all:
            sub = np.sort(np.random.default_rng(seed).choice(n_all, n_vertex_samples, replace=False))
        else:
            sub = np.arange(n_all)
        rest_v, weights = torch.as_tensor(avatar.vertices[sub]), torch.as_tensor(avatar.weights[sub])
        tv_sub = torch.as_tensor(tv[:, sub]).repeat(R, 1, 1)

    def objective(z: torch.Tensor) -> torch.Tensor:
        pos, rot = lbs.joint_chain(model.decode_rotmats(z), joints0, parents, t)
        loss = ((pos - tj_t) ** 2).sum(-1).mean(-1)
        if use_markers:
            loss = loss + (marker_radius**2 / 3) * ((rot - Rg_t) ** 2).sum((-1, -2)).mean(-1)
        if use_verts:
            # Skinning transforms A_j = [R_j | p_j - R_j t_j] straight from the lean FK.
            A = lbs.skinning_transforms_from_chain(pos, rot, joints0)
            M = torch.einsum("nj,bjk->bnk", weights, A.reshape(len(z), J, 12)).reshape(len(z), -1, 3, 4)
            pv = (M[..., :3] @ rest_v[..., None])[..., 0] + M[..., 3]
            loss = loss + vertex_weight * ((pv - tv_sub) ** 2).sum(-1).mean(-1)
        return loss + code_weight * (z * z).sum(-1) / model.cfg.latent_dim

    _minimise(objective, z, lr, iterations, "fit pose codes", progress)

    with torch.no_grad():
        best = objective(z).reshape(R, B).argmin(0)
        pick = best * B + torch.arange(B)
        zb, tb = z.detach()[pick], t[pick]
        rot = model.decode_rotmats(zb)
        G = lbs.forward_kinematics(rot, joints0, parents, tb)
        jerr = (G[..., :3, 3] - torch.as_tensor(tj)).norm(dim=-1).mean(-1)
        verr = torch.full((B,), float("nan"))
        if tv is not None:
            A = lbs.skinning_transforms(G, joints0)
            pv = lbs.blend(torch.as_tensor(avatar.vertices), torch.as_tensor(avatar.weights), A)
            verr = (pv - torch.as_tensor(tv)).norm(dim=-1).mean(-1)
    return PoseFit(
        codes=zb.numpy(),
        poses=lbs.matrix_to_axis_angle(rot).numpy().astype(np.float32),
        transl=tb.numpy().astype(np.float32),
        joint_error=jerr.numpy(),
        vertex_error=verr.numpy(),
        iterations=iterations,
        measured_poses=None if tv is None else lbs.global_to_local(Rg, parents),
    )


# ---------------------------------------------------------------------------------------------
# Fitting bone directions of any biped skeleton
# ---------------------------------------------------------------------------------------------

#: Fewest bones :func:`fit_bone_directions` accepts: pelvis plus three more joints.
MIN_BONES = 3

# Left/right pairs whose line gives a frame's heading, best first (hips are the least posed).
_HEADING_PAIRS = ("upperleg", "upperarm", "clavicle", "shoulder", "lowerleg", "lowerarm", "foot", "wrist")


@dataclass
class BoneFit:
    """Result of :func:`fit_bone_directions`.

    Attributes
    ----------
    codes : (B, latent_dim) float32 fitted pose codes.
    poses : (B, 21, 3) float32 decoded axis-angle poses.
    direction_error_deg : (B,) float32 mean angle between fitted and target bone directions.
    per_bone_error_deg : (B, nbones) float32 angle per bone, degrees.
    bones : nbones ``(joint, ancestor)`` pairs of our joint names: the bone from the joint's
        nearest given ancestor to the joint.
    heading_deg : (B,) float32 yaw about +Y removed from each target frame before fitting (zeros
        unless ``remove_heading``); rotate the fitted pose by it to put the heading back.
    iterations : optimiser steps taken.
    """

    codes: np.ndarray
    poses: np.ndarray
    direction_error_deg: np.ndarray
    per_bone_error_deg: np.ndarray
    bones: tuple[tuple[str, str], ...]
    heading_deg: np.ndarray
    iterations: int

    @property
    def mean_error_deg(self) -> float:
        """Mean bone-direction error over all frames and bones, degrees."""
        return float(self.per_bone_error_deg.mean())


def bones_of(given, skeleton: Skeleton = HUMAN) -> tuple[tuple[int, int], ...]:
    """The bones a set of our joints defines: each given joint but the root, with its nearest
    given ancestor.

    Parameters
    ----------
    given : our joint indices (or names), the root among them.
    skeleton : the skeleton of the joints (default :data:`~zptlib.core.skeleton.HUMAN`).

    Returns
    -------
    ``(joint, ancestor)`` index pairs, joints ascending.
    """
    idx = {skeleton.joint_index(g) if isinstance(g, str) else int(g) for g in given}
    if 0 not in idx:
        raise ValueError(f"the root joint {skeleton.joint_names[0]!r} must be given")
    out = []
    for j in sorted(idx - {0}):
        a = int(skeleton.parents[j])
        while a not in idx:
            a = int(skeleton.parents[a])
        out.append((j, a))
    return tuple(out)


def _partial_global_rotations(
    unit: np.ndarray, bones, rest_joints: np.ndarray, skeleton: Skeleton = HUMAN
) -> np.ndarray:
    """Global bone rotations of the avatar that point its bones along target directions.

    The joints between a given joint and the given joints below it move rigidly with it; its
    rotation is the Kabsch rotation of the avatar's rest vectors to those joints onto the target
    directions re-scaled to the avatar's lengths (for one joint below, the shortest swing from
    the parent's frame: no twist). Joints with no given joint below keep their parent's rotation.
    With every joint given this is :func:`initial_pose` on the avatar's joints re-scaled along the
    target's bone directions.

    Parameters
    ----------
    unit : (B, nbones, 3) unit target bone directions, in ``bones`` order.
    bones : ``(joint, ancestor)`` index pairs (:func:`bones_of`).
    rest_joints : (J, 3) rest joints of the avatar.
    skeleton : the avatar's skeleton (default :data:`~zptlib.core.skeleton.HUMAN`, J = 21).

    Returns
    -------
    (B, J, 3, 3) float64.
    """
    B, J = unit.shape[0], skeleton.num_joints
    par = skeleton.parents
    below = {a: [] for _, a in bones}
    for k, (j, a) in enumerate(bones):
        below[a].append((j, k))
    anchor = {0: 0}  # joint -> the given joint it moves rigidly with (if a given joint is below)
    for j, a in bones:
        anchor[j] = j
        m = int(par[j])
        while m != a:
            anchor[m] = a
            m = int(par[m])
    Rg = np.tile(np.eye(3), (B, J, 1, 1))
    for j in range(J):
        Rp = Rg[:, par[j]] if j > 0 else np.tile(np.eye(3), (B, 1, 1))
        if anchor.get(j, -1) not in (j, -1):
            Rg[:, j] = Rg[:, anchor[j]]
        elif anchor.get(j) == j and below.get(j):
            d = [c for c, _ in below[j]]
            P = rest_joints[d] - rest_joints[j]
            Q = unit[:, [k for _, k in below[j]]] * np.linalg.norm(P, axis=-1)[None, :, None]
            if len(d) == 1:
                a_p = np.einsum("bij,j->bi", Rp, P[0] / np.linalg.norm(P[0]))
                Rg[:, j] = swing(a_p, Q[:, 0] / np.linalg.norm(Q[:, 0], axis=-1, keepdims=True)) @ Rp
            else:
                Rg[:, j] = kabsch(np.broadcast_to(P, Q.shape).astype(np.float64), Q.astype(np.float64))
        else:
            Rg[:, j] = Rp
    return Rg


def _heading(target: np.ndarray, given: list[int]) -> np.ndarray:
    """(B,) radians: the yaw about +Y of each frame's left-right line (the first given pair)."""
    for base in _HEADING_PAIRS:
        lj, rj = HUMAN.joint_index(f"{base}.L"), HUMAN.joint_index(f"{base}.R")
        if lj in given and rj in given:
            left = target[:, given.index(lj)] - target[:, given.index(rj)]
            if (np.hypot(left[:, 0], left[:, 2]) > 1e-9).all():
                return np.arctan2(-left[:, 2], left[:, 0])
    raise ValueError(
        "remove_heading needs a left/right pair of joints that is not vertical in every frame "
        f"(one of {[f'{b}.L/.R' for b in _HEADING_PAIRS]})"
    )


def _rot_y(theta: np.ndarray) -> np.ndarray:
    """(B,) radians -> (B, 3, 3) rotations about +Y."""
    c, s = np.cos(theta), np.sin(theta)
    o, i = np.zeros_like(c), np.ones_like(c)
    return np.stack([c, o, s, o, i, o, -s, o, c], -1).reshape(-1, 3, 3)


def fit_bone_directions(
    joints,
    names,
    *,
    name_map=None,
    model: PosePrior | None = None,
    avatar=None,
    config: BoneFitConfig = BoneFitConfig(),
    remove_heading: bool = False,
    seed: int = 0,
    progress: bool = False,
) -> BoneFit:
    """Fit pose codes so that the avatar's bones point where the bones of any biped skeleton point.

    The joints of another skeleton (Mixamo, CMU mocap, a stylized character's own rig) have other
    proportions, another scale and often only some of our joints, so positions cannot be
    matched; directions can. A bone is a given joint with its nearest given ancestor
    (:func:`bones_of`: with the clavicles missing, the bone ``spine_upper -> upperarm``), and::

        min_z  mean_bones (1 - cos(d_b(z), d*_b)) + w_z ||z||^2 / d

    where ``d_b(z)`` is the unit direction of bone ``b`` of the avatar posed by ``decode(z)``
    (forward kinematics, :func:`zptlib.core.lbs.joint_chain`) and ``d*_b`` the target's. Scale and
    proportions drop out; twists about a bone and leaf rotations that no bone sees (head, wrists,
    feet without a joint below them) come from the prior. The codes start at the encoder applied to
    a geometric guess (the avatar's bones swung onto the target directions, see
    :func:`initial_pose`); all frames (and restarts) are one batch for Adam, on one thread.

    Speed and accuracy, 30 poses of the prior on a skeleton with other proportions (long legs,
    short arms, big head), one thread: all 21 joints 0.5 s of CPU with the default 60 steps
    (17 ms per frame; the warm start alone 0.6 ms per frame), mean bone error 0.7 degrees
    (worst frame 1.4; 3.5 after the warm start, 1.1 after 30 steps); 14 joints (pelvis, head,
    shoulders, elbows, wrists, hips, knees, ankles) 15 ms per frame, 1.2 degrees (worst frame 2.3).

    Parameters
    ----------
    joints : (B, J', 3) or (J', 3) joint positions of the user's skeleton in the canonical frame
        (Y up, facing +Z, +X the character's left; any unit, any proportions); B frames of a clip.
    names : J' joint names: ours (``zptlib.core.skeleton.HUMAN.joint_names``) or, through
        ``name_map``, another rig's. The pelvis and at least three more of our joints must be
        among them (:data:`MIN_BONES` bones); joints with no counterpart in the map are dropped.
    name_map : None (our names), ``"auto"``, a rig of :data:`zptlib.core.skeleton.JOINT_NAME_MAPS`
        (``"mixamo"``, ``"cmu"``) or a dict ``their name -> our name or None``
        (:func:`zptlib.core.skeleton.resolve_joint_names`).
    model : the prior (default: the committed checkpoint).
    avatar : a Character whose rest joints define the posed bones (default: the prior's, which
        are ``average_human().joints``).
    config : :class:`BoneFitConfig` (steps, rate, ``w_z``, restarts).
    remove_heading : rotate each frame about +Y so that its hips (or shoulders, ...) line points
        along +X before fitting: for clips that turn further than the pelvis's +-40 degree yaw
        limit. The yaw removed is returned as ``heading_deg``.
    seed : seed of the random restarts.
    progress : show a tqdm bar.

    Returns
    -------
    :class:`BoneFit`.

    Raises
    ------
    ValueError
        On wrong shapes, NaN, unknown / duplicate / missing names, fewer than :data:`MIN_BONES`
        bones, or a bone of zero length (two given joints on top of each other).
    """
    with _single_thread():
        c = config
        return _fit_bone_directions(
            joints, names, name_map, model, avatar, c.iterations, c.lr, c.code_weight, c.restarts,
            remove_heading, seed, progress,
        )  # fmt: skip


def target_bones(joints, names, name_map, skeleton: Skeleton = HUMAN):
    """Check the input; (B, nbones, 3) float64 bone vectors, the bones, the given joints, their positions
    (``skeleton``'s joints, default the human's)."""
    x = np.asarray(joints, dtype=np.float64)
    if isinstance(names, str):
        raise ValueError("names must be a sequence of joint names, got one string")
    names = list(names)
    if x.ndim == 2:
        x = x[None]
    if x.ndim != 3 or x.shape[-1] != 3 or x.shape[1] != len(names) or x.shape[0] == 0:
        raise ValueError(
            f"joints must be (B, {len(names)}, 3) or ({len(names)}, 3) for the names, got {x.shape}"
        )
    if not np.isfinite(x).all():
        raise ValueError("joints contain NaN or infinite values")
    match = resolve_joint_names(names, name_map, skeleton=skeleton)
    given = [int(j) for j in match.joint_index]
    tgt = x[:, match.source_index]
    bones = bones_of(given, skeleton)
    if len(bones) < MIN_BONES:
        raise ValueError(
            f"too few joints: got {match.joint_names(skeleton)}, need the pelvis and at least {MIN_BONES} more"
        )
    vec = np.stack([tgt[:, given.index(j)] - tgt[:, given.index(a)] for j, a in bones], 1)
    length = np.linalg.norm(vec, axis=-1)
    scale = max(float(np.ptp(tgt.reshape(-1, 3), axis=0).max()), 1e-12)
    short = sorted({bones[k] for k in np.flatnonzero((length < 1e-6 * scale).any(0))})
    if short:
        pairs = [(skeleton.joint_names[j], skeleton.joint_names[a]) for j, a in short]
        raise ValueError(f"bones of zero length (the joints coincide; map one of them to None): {pairs}")
    return vec, bones, given, tgt


def _fit_bone_directions(
    joints, names, name_map, model, avatar, iterations, lr, code_weight, restarts, remove_heading,
    seed, progress,
) -> BoneFit:  # fmt: skip
    if iterations < 0 or restarts < 1:
        raise ValueError(f"iterations must be >= 0 and restarts >= 1, got {iterations}, {restarts}")
    model = model if model is not None else load_pose_prior()
    if model.skeleton is not HUMAN:
        raise ValueError(
            f"fit_bone_directions reads biped (human) joint names; this prior is over the "
            f"{model.skeleton.name!r} skeleton: use fit_pose_code"
        )
    vec, bones, given, tgt = target_bones(joints, names, name_map)
    rest_j = np.asarray(avatar.joints if avatar is not None else model.rest_joints.numpy(), np.float64)
    B = len(vec)
    heading = np.zeros(B)
    if remove_heading:
        heading = _heading(tgt, given)
        vec = np.einsum("bij,bnj->bni", _rot_y(-heading), vec)
    unit = vec / np.linalg.norm(vec, axis=-1, keepdims=True)

    Rg = _partial_global_rotations(unit, bones, rest_j)
    with torch.no_grad():
        z_geo = model.encode(torch.as_tensor(lbs.global_to_local(Rg, HUMAN.parents)))
    g = torch.Generator().manual_seed(int(seed))
    starts = [z_geo] + ([torch.zeros_like(z_geo)] if restarts > 1 else [])
    starts += [0.7 * torch.randn(z_geo.shape, generator=g) for _ in range(restarts - 2)]
    R = len(starts)
    z = torch.cat(starts).clone().requires_grad_(True)
    joints0 = torch.as_tensor(rest_j, dtype=torch.float32)
    child = torch.as_tensor([j for j, _ in bones])
    anc = torch.as_tensor([a for _, a in bones])
    u = torch.as_tensor(unit, dtype=torch.float32).repeat(R, 1, 1)

    def directions(z: torch.Tensor) -> torch.Tensor:
        pos, _ = lbs.joint_chain(model.decode_rotmats(z), joints0, HUMAN.parents)
        v = pos[:, child] - pos[:, anc]
        return v / v.norm(dim=-1, keepdim=True).clamp_min(1e-9)

    def objective(z: torch.Tensor) -> torch.Tensor:
        cos = (directions(z) * u).sum(-1)
        return (1 - cos).mean(-1) + code_weight * (z * z).sum(-1) / model.cfg.latent_dim

    _minimise(objective, z, lr, iterations, "fit bone directions", progress)

    with torch.no_grad():
        pick = objective(z).reshape(R, B).argmin(0) * B + torch.arange(B)
        zb = z.detach()[pick]
        d, ub = directions(zb), u[:B]
        # atan2 of sine and cosine stays accurate at small angles, where arccos does not.
        err = torch.rad2deg(torch.atan2(torch.linalg.cross(d, ub).norm(dim=-1), (d * ub).sum(-1)))
        rot = model.decode_rotmats(zb)
    return BoneFit(
        codes=zb.numpy(),
        poses=lbs.matrix_to_axis_angle(rot).numpy().astype(np.float32),
        direction_error_deg=err.mean(-1).numpy(),
        per_bone_error_deg=err.numpy(),
        bones=tuple((HUMAN.joint_names[j], HUMAN.joint_names[a]) for j, a in bones),
        heading_deg=np.degrees(heading).astype(np.float32),
        iterations=iterations,
    )


def rest_relative_rotations(
    joints,
    rest,
    names,
    name_map=None,
    *,
    avatar=None,
    rotations=None,
    rotation_names=None,
    skeleton: Skeleton = HUMAN,
) -> np.ndarray:
    """Global rotations of our joints that turn each bone as the source turns it from its own rest.

    An animator's retargeting: with ``R(x)`` the global rotations that point the avatar's bones
    along the bones of the source skeleton in pose ``x`` (:func:`_partial_global_rotations`: Kabsch
    over the bones below a joint, the shortest swing for one), the result is
    ``G = R(posed) R(rest)^T`` per joint. The source's rest therefore gives the identity (the
    avatar's own rest, exactly), an A-pose source rest drives a T-pose avatar by how far each bone
    moved from the A-pose, and the root turns freely (no joint limit, no prior).

    Parameters
    ----------
    joints : (B, J', 3) or (J', 3) posed joint positions of the source, canonical axes.
    rest : (J', 3) the source's rest joint positions, same names, same axes.
    names, name_map : as :func:`fit_bone_directions`.
    avatar : a Character whose rest joints are ours (default: the prior's average human).
    rotations : optional (B, J', 3, 3) the source joints' own world rotations relative to their rest
        (a rig's ``W_posed W_rest^-1``, canonical axes). Given, each of our joints that a source
        joint maps to takes that rotation, twist included, and every other joint its nearest
        mapped ancestor's (it moves rigidly with it): a rig's leg turns even when no knee is mapped.
    rotation_names : the names of ``rotations``' joints (default ``names``): a rig's joint that sits
        where another one does (a torso on the hips) has no bone, so no position, but its turn.
    skeleton : our skeleton (default :data:`~zptlib.core.skeleton.HUMAN`; the quadruped's takes an
        ``avatar``, :func:`zptlib.core.quadruped.average_quadruped`).

    Returns
    -------
    (B, J, 3, 3) float64 global rotations of ``skeleton``'s joints (relative to the avatar's rest).
    """
    if rotations is not None:
        return _given_rotations(joints, names, name_map, rotations, rotation_names, skeleton)
    posed_vec, bones, _, _ = target_bones(joints, names, name_map, skeleton)
    rest_vec, bones_r, _, _ = target_bones(
        np.asarray(rest, dtype=np.float64)[None], names, name_map, skeleton
    )
    if bones != bones_r:  # pragma: no cover - the same names give the same bones
        raise ValueError("rest and posed joints define different bones")
    rest_j = np.asarray(
        avatar.joints if avatar is not None else load_pose_prior().rest_joints.numpy(), np.float64
    )
    unit_p = posed_vec / np.linalg.norm(posed_vec, axis=-1, keepdims=True)
    unit_r = rest_vec / np.linalg.norm(rest_vec, axis=-1, keepdims=True)
    r_posed = _partial_global_rotations(unit_p, bones, rest_j, skeleton)
    r_rest = _partial_global_rotations(unit_r, bones, rest_j, skeleton)
    return r_posed @ np.swapaxes(r_rest, -1, -2)


def _given_rotations(
    joints, names, name_map, rotations, rotation_names=None, skeleton: Skeleton = HUMAN
) -> np.ndarray:
    """:func:`rest_relative_rotations` from the source joints' own rotations ``(B, J'', 3, 3)``."""
    target_bones(joints, names, name_map, skeleton)  # the positions' checks
    rot_names = list(names if rotation_names is None else rotation_names)
    match = resolve_joint_names(rot_names, name_map, skeleton=skeleton)
    r = np.asarray(rotations, dtype=np.float64)
    r = r[None] if r.ndim == 3 else r
    x = np.asarray(joints)
    b = 1 if x.ndim == 2 else x.shape[0]
    if r.shape != (b, len(rot_names), 3, 3) or not np.isfinite(r).all():
        raise ValueError(f"rotations must be ({b}, {len(rot_names)}, 3, 3) finite matrices, got {r.shape}")
    from zptlib.core.lbs import nearest_rotation

    r = nearest_rotation(r)  # a rig's scale or shear is not a turn
    out = np.tile(np.eye(3), (b, skeleton.num_joints, 1, 1))
    src_of = {int(j): int(k) for j, k in zip(match.joint_index, match.source_index, strict=True)}
    for j in range(skeleton.num_joints):
        if j in src_of:
            out[:, j] = r[:, src_of[j]]
        elif j > 0:
            out[:, j] = out[:, int(skeleton.parents[j])]
    return out


def _carrier(a: int, j: int, seated: set[int], skeleton: Skeleton = HUMAN) -> int:
    """The joint whose turn carries the bone from our joint ``a`` down to ``j``: the deepest of
    ``seated`` strictly between them, else ``a``."""
    m = int(skeleton.parents[j])
    while m != a:
        if m in seated:
            return m
        m = int(skeleton.parents[m])
    return a


def rest_relative_error(
    joints, rest, names, name_map, rotations, seated=None, skeleton: Skeleton = HUMAN
) -> np.ndarray:
    """How exactly retargeting rotations reproduce each source bone's turn from its own rest, degrees.

    Bone ``b`` from joint ``a`` to joint ``j`` of the source turns from its rest direction ``r_b``
    to its posed one ``p_b``; the retargeted pose turns it by ``G_a`` (the global rotation of ``a``,
    :func:`rest_relative_rotations`). The error is the angle between ``G_a r_b`` and ``p_b``: zero for
    a joint with one bone below it, the Kabsch residual where several bones hang from one joint (the
    pelvis, the chest) and their angles change.

    Parameters
    ----------
    joints, rest, names, name_map : as :func:`rest_relative_rotations`.
    rotations : (B, J, 3, 3) the retargeted global rotations.
    seated : our joints that were given a rig's turn but no position (they sit on another joint,
        ``rotation_names`` of :func:`rest_relative_rotations`): a bone through one is carried by it.
    skeleton : our skeleton (default :data:`~zptlib.core.skeleton.HUMAN`).

    Returns
    -------
    (B, nbones) float64 degrees.
    """
    posed_vec, bones, _, _ = target_bones(joints, names, name_map, skeleton)
    rest_vec, _, _, _ = target_bones(np.asarray(rest, dtype=np.float64)[None], names, name_map, skeleton)
    up = posed_vec / np.linalg.norm(posed_vec, axis=-1, keepdims=True)
    ur = rest_vec[0] / np.linalg.norm(rest_vec[0], axis=-1, keepdims=True)
    # A bone is carried by its start joint's turn, or by the deepest joint on its way down that has a
    # turn of its own but no position (a rig's torso sitting on its hips: it starts there too).
    carriers = [_carrier(a, j, set(seated or ()), skeleton) for j, a in bones]
    g = np.asarray(rotations, dtype=np.float64)[:, carriers]  # (B, nbones, 3, 3)
    got = np.einsum("bnij,nj->bni", g, ur)
    cross = np.linalg.norm(np.cross(got, up), axis=-1)
    return np.degrees(np.arctan2(cross, np.sum(got * up, axis=-1)))
