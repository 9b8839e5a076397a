"""The implicit pose deformation module ``M(x, s, m) -> dx`` (paper Sec. 4.2, Fig. 3) and its loss.

``M`` maps a surface point ``x`` of a character in rest pose, the character's shape code ``s``
(the 64-d global code of :mod:`zptlib.models.shape`) and a 32-d pose code ``m`` (the latent of the pose
prior, :mod:`zptlib.models.pose_prior`, the kit's VPoser) to the point's offset towards the pose. It
sees points one by one, so it is agnostic to mesh topology and resolution: a stylized mesh of
any vertex count is deformed by evaluating ``M`` at its vertices (:func:`deform`).

Frames and units: ``x`` is in the shape module's unit-height frame
(:func:`zptlib.models.shape.normalize_points`: ``(x - (0, h/2, 0)) / h``) and so is the offset: the
offset in metres is ``h dx``, which is the paper's convention of scaling every character to 1 m.

Inputs (:class:`PoseDeformConfig`):

- ``gamma(x)``: ``x`` and ``fourier_octaves`` octaves of Fourier features
  (:func:`zptlib.models.shape.fourier_features`);
- ``s``, and optionally two reads of the frozen shape module at ``x``: the local latent grid
  ``z(x)`` (``use_local``) and the decoder's point embedding ``e = F([gamma(x), z(x), s])``
  (``use_embedding``); :func:`shape_features` computes them;
- ``m``, and optionally features the frozen pose-prior decoder computes from it
  (``pose_input``): the 6D representation of the decoded local rotations, or of the global bone
  rotations (the rotations chained down the skeleton, which need no joint positions). They are
  functions of ``m`` alone, so the module's input stays ``(x, s, m)``; they only make the bone
  rotations linearly readable instead of asking the MLP to learn the decoder and the chain.

Offset heads (``head``):

- ``"parts"`` (default, part-aware): a transform net ``T(s, m)`` predicts one rigid transform
  ``(R_k, t_k)`` per part (``num_parts``, the 17 parts of the config's skeleton, human or quadruped;
  rotations in the continuous 6D representation, Zhou et al. 2019, about a pivot ``c_k(s)``
  learned from the code), an assignment ``w(x)`` blends them (linear blend skinning of
  the part transforms), and a small residual MLP on the point features adds what a blend of
  rigid motions cannot express::

      dx = sum_k w_k(x) (R_k x + t_k) - x + r(gamma(x), s, m)

  ``w`` is the softmax of learned logits ``W(gamma(x), [z(x), e,] s)`` (``part_source="learned"``),
  of the shape module's part logits ``P(e)`` at ``x`` (``"shape"``), or the one-hot of a part
  label given with the points (``"labels"``: the rig's parts in training, the shape module's
  predicted parts at test); it never depends on the pose, so a clip re-uses it for every frame. A plain MLP on raw ``x`` has to bend a smooth
  function of ``x`` into the rigid motion of a forearm 60 cm from the pelvis; here that motion
  is one matrix, exact for any distance.
  With ``part_source="labels"`` and ``residual=False`` the head is a *part-level* method: every
  part moves rigidly by its own transform, the family of the paper's NBS and SPT baselines
  (``checkpoints/part_level.pt``, row (b) of the results tables).
  With ``kinematic`` (the committed module, ``checkpoints/pose_kinematic.pt``) the transforms
  are not predicted: ``R_k`` are the pose's own global bone rotations (decoded from ``m``, or, when
  the source's rotations are known, those: ``deform(..., poses=)``, measured on a posed source avatar
  by :attr:`zptlib.fitting.pose_fit.PoseFit.measured_poses`, which the 32 numbers of ``m`` only approximate)
  and ``t_k`` turns each
  joint region about the character's rest joint (:func:`kinematic_transforms`, linear blend
  skinning's transforms), the joints read from ``w`` over the character's surface by a linear
  regressor (:mod:`zptlib.models.joints`, :meth:`PoseDeformation.estimate_joints`; built by
  :mod:`zptlib.train.train_joints`). ``M`` stays a function of ``(x, s, m)`` and the character's surface:
  nothing of a rig is given.
- ``"mlp"``: the paper's plain implicit function, an MLP on ``[gamma(x), (z, e,) s, m]``.

At initialisation every head outputs zero (identity transforms and zero-initialised output layers;
the blend of identities is exact up to float round-off, ~1e-7): training starts from "do nothing".

The loss :func:`deformation_loss` is the paper's ``L_D``. Training: :mod:`zptlib.train.train_pose`.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from zptlib.io import checkpoint as ckpt_io
from zptlib.core import lbs
from zptlib.core import mesh as meshlib
from zptlib.models.joints import centroid_features, feature_dim, point_masses, predict_joints
from zptlib.models.pose_prior import PosePrior, PosePriorConfig
from zptlib.models.shape import (
    ShapeAutoDecoder,
    ShapeDecoder,
    denormalize_points,
    fourier_features,
    mlp,
    normalize_points,
)
from zptlib.core.skeleton import HUMAN, Skeleton
from zptlib.core.skeleton import get as get_skeleton

__all__ = [
    "PoseDeformConfig",
    "PartTransforms",
    "ShapeFeatures",
    "DeformOutput",
    "PoseDeformation",
    "rotation_from_6d",
    "blend_rigid",
    "kinematic_transforms",
    "blend_part_probabilities",
    "fuses_parts",
    "deformation_loss",
    "shape_features",
    "deform",
    "rest_joints",
    "load_pose_deform",
    "CHECKPOINT_KIND",
    "COMMITTED_CHECKPOINT",
    "COMMITTED_CHECKPOINTS",
]

#: ``kind`` of the checkpoints of this module (:mod:`zptlib.io.checkpoint`).
CHECKPOINT_KIND = "pose_deform"
HEADS = ("parts", "mlp")
PART_SOURCES = ("learned", "shape", "labels")
POSE_INPUTS = ("code", "code+local", "code+global")


@dataclass(frozen=True)
class PoseDeformConfig:
    """Sizes and switches of ``M`` (reasons in the module docstring).

    Attributes
    ----------
    code_dim : shape code size d (the shape module's, 64).
    pose_dim : pose code size (the pose prior's latent, 32).
    head : ``"parts"`` (blended per-part rigid transforms + residual) or ``"mlp"`` (plain MLP).
    part_source : where the part weights of the ``"parts"`` head come from: ``"learned"`` (an
        assignment MLP on the point features and ``s``), ``"shape"`` (softmax of the shape
        module's part logits at ``x``; needs ``num_parts`` equal to its K) or ``"labels"`` (one-hot
        of a part label in ``[0, num_parts)`` passed with every point).
    residual : whether the ``"parts"`` head adds the residual MLP ``r`` (False: a blend of rigid
        transforms only).
    kinematic : the ``"parts"`` head's transforms by forward kinematics instead of the transform
        net: the pose's own decoded bone rotations about the character's rest joints
        (:func:`kinematic_transforms`), the joints read from ``M``'s blend weights over the
        character's surface by a linear regressor (:mod:`zptlib.models.joints`, the buffer
        ``joint_regressor``); needs one transform per joint and ``pose_input="code+global"``.
    num_parts : rigid transforms K of the ``"parts"`` head (17: the parts of the skeleton; its joint
        count for one transform per joint).
    fourier_octaves : octaves L of ``gamma(x)`` (``3 + 6 L`` numbers; 0: raw ``x``).
    use_local, local_channels : feed the shape module's local grid ``z(x)`` (C channels).
    use_embedding, embed_dim : feed the shape decoder's point embedding ``e`` (E numbers).
    pose_input : ``"code"`` (``m`` only, the paper), ``"code+local"`` (``m`` and the 6D of the
        J decoded local rotations: 126 numbers for the human's 21 joints, 144 for the quadruped's
        24) or ``"code+global"`` (``m`` and the 6D of the J global bone rotations).
    transform_hidden, transform_layers : the transform net ``T([s, m-features]) -> K x 9``.
    assign_hidden, assign_layers : the assignment MLP ``W`` (``part_source="learned"``).
    residual_hidden, residual_layers : the residual MLP ``r`` of the ``"parts"`` head.
    mlp_hidden, mlp_layers : the ``"mlp"`` head (5 x 256: the prototype's size).
    skeleton : name of the rig the pose codes are over (:func:`zptlib.core.skeleton.get`: ``"human"``, the
        committed modules, or ``"quadruped"``): its joint count sizes the decoded-rotation input and
        its parents chain the global rotations. Checkpoints written before the field load as human.

    Trainable parameters with the defaults: 247,968 (``"parts"``: transform net 222 -> 2 x 256
    -> 153, 162k; pivots 3k; assignment 103 -> 2 x 128 -> 17, 32k; residual 261 -> 2 x 128 -> 3,
    51k) against 331,011 for the ``"mlp"`` head; per point the ``"parts"`` head costs about 45k
    multiply-adds (the transforms are computed once per pair), the ``"mlp"`` head about 270k.
    The frozen pose-prior copy (``pose_input != "code"``) adds 672k untrained parameters.
    """

    code_dim: int = 64
    pose_dim: int = 32
    head: str = "parts"
    part_source: str = "learned"
    num_parts: int = HUMAN.num_parts
    fourier_octaves: int = 6
    use_local: bool = False
    local_channels: int = 8
    use_embedding: bool = False
    embed_dim: int = 64
    pose_input: str = "code+global"
    transform_hidden: int = 256
    transform_layers: int = 2
    assign_hidden: int = 128
    assign_layers: int = 2
    residual_hidden: int = 128
    residual_layers: int = 2
    residual: bool = True
    kinematic: bool = False
    mlp_hidden: int = 256
    mlp_layers: int = 5
    skeleton: str = HUMAN.name

    def __post_init__(self):
        get_skeleton(self.skeleton)  # a clear error for an unknown skeleton
        for name, allowed in (("head", HEADS), ("part_source", PART_SOURCES), ("pose_input", POSE_INPUTS)):
            if getattr(self, name) not in allowed:
                raise ValueError(
                    f"PoseDeformConfig.{name} must be one of {allowed}, got {getattr(self, name)!r}"
                )
        for name in ("code_dim", "pose_dim", "num_parts", "transform_hidden", "assign_hidden",
                     "residual_hidden", "mlp_hidden", "local_channels", "embed_dim"):  # fmt: skip
            if int(getattr(self, name)) < 1:
                raise ValueError(f"PoseDeformConfig.{name} must be >= 1, got {getattr(self, name)}")
        for name in ("fourier_octaves", "transform_layers", "assign_layers", "residual_layers", "mlp_layers"):
            if int(getattr(self, name)) < 0:
                raise ValueError(f"PoseDeformConfig.{name} must be >= 0, got {getattr(self, name)}")
        if self.kinematic and (
            self.head != "parts" or self.num_parts != self.skel.num_joints or self.pose_input != "code+global"
        ):
            raise ValueError(
                "kinematic transforms need the 'parts' head, one transform per joint "
                f"(num_parts={self.skel.num_joints}) and pose_input='code+global'; got head={self.head!r}, "
                f"num_parts={self.num_parts}, pose_input={self.pose_input!r}"
            )

    @property
    def skel(self) -> Skeleton:
        """The :class:`~zptlib.core.skeleton.Skeleton` named by ``skeleton``."""
        return get_skeleton(self.skeleton)

    @property
    def point_dim(self) -> int:
        """Per-point input size: ``gamma(x)`` plus the optional shape reads."""
        return (
            3
            + 6 * self.fourier_octaves
            + (self.local_channels if self.use_local else 0)
            + (self.embed_dim if self.use_embedding else 0)
        )

    @property
    def pose_feature_dim(self) -> int:
        """Size of the pose input: ``m`` plus the decoded rotations' 6D (if any)."""
        return self.pose_dim + (0 if self.pose_input == "code" else 6 * self.skel.num_joints)

    @property
    def needs_shape_module(self) -> bool:
        """Whether the inputs include reads of the shape module (:func:`shape_features`)."""
        return self.use_local or self.use_embedding or (self.head == "parts" and self.part_source == "shape")

    @property
    def needs_pose_prior(self) -> bool:
        """Whether the pose features need the pose prior's decoder."""
        return self.pose_input != "code"


# --------------------------------------------------------------------------------------------------
# Pure functions
# --------------------------------------------------------------------------------------------------


def rotation_from_6d(d6: torch.Tensor) -> torch.Tensor:
    """Continuous 6D representation -> rotation matrix (Gram-Schmidt, Zhou et al. CVPR 2019).

    The inverse of :func:`zptlib.core.lbs.rotation_6d` (which keeps the first two columns).

    Parameters
    ----------
    d6 : (..., 6) float, two 3-vectors ``a1, a2`` (need not be orthonormal).

    Returns
    -------
    (..., 3, 3) float rotation matrices with columns ``b1 = a1 / |a1|``,
    ``b2 = normalise(a2 - (b1 . a2) b1)``, ``b3 = b1 x b2``.
    """
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = nn.functional.normalize(a1, dim=-1, eps=1e-8)
    b2 = nn.functional.normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, dim=-1, eps=1e-8)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)


@dataclass
class PartTransforms:
    """Per-part rigid transforms of B poses: ``x -> R_k x + t_k``.

    Attributes
    ----------
    rotation : (B, K, 3, 3) float rotations.
    translation : (B, K, 3) float translations (normalised frame).
    """

    rotation: torch.Tensor
    translation: torch.Tensor

    @staticmethod
    def identity(batch: int, parts: int, dtype=torch.float32) -> "PartTransforms":
        """``B x K`` identity transforms."""
        eye = torch.eye(3, dtype=dtype).expand(batch, parts, 3, 3).clone()
        return PartTransforms(eye, torch.zeros(batch, parts, 3, dtype=dtype))


def blend_rigid(x: torch.Tensor, weights: torch.Tensor, transforms: PartTransforms) -> torch.Tensor:
    """Linear blend of per-part rigid transforms (LBS with parts as bones):

    ``x' = sum_k w_k (R_k x + t_k)``

    Parameters
    ----------
    x : (B, N, 3) float points.
    weights : (B, N, K) float blend weights (rows summing to 1 for a convex blend).
    transforms : B x K transforms.

    Returns
    -------
    (B, N, 3) float blended positions.
    """
    B, K = transforms.translation.shape[:2]
    if weights.shape[-1] != K or weights.shape[:2] != x.shape[:2]:
        raise ValueError(f"weights {tuple(weights.shape)} do not match x {tuple(x.shape)} and K = {K}")
    Rt = torch.cat([transforms.rotation, transforms.translation[..., None]], dim=-1).reshape(B, K, 12)
    # Blend the 3 x 4 matrices first: K x 12 per point instead of K transformed copies of x.
    Mx = torch.einsum("bnk,bkc->bnc", weights, Rt).reshape(*x.shape[:2], 3, 4)
    return (Mx[..., :3] @ x[..., None])[..., 0] + Mx[..., 3]


def kinematic_transforms(
    joints: torch.Tensor, rotations: torch.Tensor, parents: np.ndarray
) -> PartTransforms:
    """Per-joint rigid transforms of a skeleton posed by global bone rotations (linear blend
    skinning's ``A_k``, the root kept in place):

    ``p_0 = J_0``,  ``p_k = p_parent(k) + R_parent(k) (J_k - J_parent(k))``,  ``x -> R_k x + (p_k - R_k J_k)``

    Parameters
    ----------
    joints : (B, K, 3) float rest joint positions (any frame; the transforms act in it).
    rotations : (B, K, 3, 3) float global bone rotations ``R_k`` (the local rotations chained down
        the skeleton, :func:`zptlib.core.lbs.joint_chain`).
    parents : (K,) int parent indices, -1 for the root; parents precede children.

    Returns
    -------
    B x K :class:`PartTransforms`.
    """
    if joints.ndim != 3 or joints.shape[-1] != 3 or rotations.shape != (*joints.shape, 3):
        raise ValueError(f"joints {tuple(joints.shape)} and rotations {tuple(rotations.shape)} do not match")
    if len(parents) != joints.shape[1]:
        raise ValueError(f"{len(parents)} parents for {joints.shape[1]} joints")
    pos = [joints[:, 0]]
    for k in range(1, joints.shape[1]):
        p = int(parents[k])
        pos.append(pos[p] + (rotations[:, p] @ (joints[:, k] - joints[:, p])[..., None])[..., 0])
    posed = torch.stack(pos, 1)
    return PartTransforms(rotations, posed - (rotations @ joints[..., None])[..., 0])


def deformation_loss(pred: torch.Tensor, target: torch.Tensor, reduction: str = "mean") -> torch.Tensor:
    """The pose deformation loss, paper Sec. 4.2:

    ``L_D = sum_x ||dx^_x - dx_x||^2``

    summed over the points (``reduction="sum"``, the paper's form) or averaged over them
    (``"mean"``, what training uses so that the learning rate does not depend on the number of
    points; the squared norm is still summed over the three coordinates). In the normalised
    frame the mean reads as a squared error in units of the character's height: ``100 sqrt(L)``
    is the RMS point error in cm of a 1 m tall character.

    Parameters
    ----------
    pred : (..., 3) float predicted offsets ``dx^``.
    target : (..., 3) float ground-truth offsets ``dx``.
    reduction : ``"mean"`` or ``"sum"`` over the points.

    Returns
    -------
    () float.
    """
    if pred.shape != target.shape or pred.shape[-1] != 3:
        raise ValueError(f"pred {tuple(pred.shape)} and target {tuple(target.shape)} must be equal (..., 3)")
    sq = ((pred - target) ** 2).sum(-1)
    if reduction == "mean":
        return sq.mean()
    if reduction == "sum":
        return sq.sum()
    raise ValueError(f"reduction must be 'mean' or 'sum', got {reduction!r}")


# --------------------------------------------------------------------------------------------------
# Reads of the shape module
# --------------------------------------------------------------------------------------------------


@dataclass
class ShapeFeatures:
    """Reads of the frozen shape module at the query points (each None when not used).

    Attributes
    ----------
    local : (B, N, C) float local latent grid ``z(x)``.
    embedding : (B, N, E) float point embedding ``e``.
    part_logits : (B, N, K) float part logits ``P(e)``.
    """

    local: torch.Tensor | None = None
    embedding: torch.Tensor | None = None
    part_logits: torch.Tensor | None = None


def _as_decoder(shape_model) -> ShapeDecoder:
    return shape_model.decoder if isinstance(shape_model, ShapeAutoDecoder) else shape_model


@torch.no_grad()
def shape_features(
    shape_model, x: torch.Tensor, code: torch.Tensor, local: torch.Tensor | None, config: PoseDeformConfig
) -> ShapeFeatures | None:
    """What ``config`` reads from the frozen shape module at points ``x`` (None if nothing).

    Parameters
    ----------
    shape_model : :class:`~zptlib.models.shape.ShapeAutoDecoder` or its :class:`~zptlib.models.shape.ShapeDecoder`.
    x : (B, N, 3) float normalised points.
    code : (B, d) float shape codes (the clean codes: the shape module describes the geometry).
    local : (B, C, R, R, R) float local grids, or None (the shape module's zeros; ignored by
        models without local codes).
    config : which reads (``use_local``, ``use_embedding``, ``part_source``).

    Returns
    -------
    :class:`ShapeFeatures` or None.
    """
    if not config.needs_shape_module:
        return None
    if shape_model is None:
        raise ValueError("this pose module reads the shape module: pass shape_model")
    dec = _as_decoder(shape_model)
    out = ShapeFeatures()
    if config.use_local:
        if not dec.config.local_resolution:
            raise ValueError("use_local needs a shape module with local codes")
        out.local = dec.sample_local(x, local)
    if config.use_embedding or config.part_source == "shape":
        e = dec.embed(x, code, local)
        if config.use_embedding:
            out.embedding = e
        if config.head == "parts" and config.part_source == "shape":
            out.part_logits = dec.part_head(e)
    return out


# --------------------------------------------------------------------------------------------------
# The module
# --------------------------------------------------------------------------------------------------


def _one_hot_parts(labels, shape: torch.Size, parts: int) -> torch.Tensor:
    """``(B, N)`` part labels -> ``(B, N, K)`` one-hot blend weights, checked."""
    if labels is None:
        raise ValueError("part_source='labels' needs the part label of every point: pass labels")
    lab = torch.as_tensor(labels).long()
    if tuple(lab.shape) != tuple(shape):
        raise ValueError(f"labels must have shape {tuple(shape)}, got {tuple(lab.shape)}")
    if len(lab.reshape(-1)) and (int(lab.min()) < 0 or int(lab.max()) >= parts):
        raise ValueError(f"part labels must lie in [0, {parts}), got [{int(lab.min())}, {int(lab.max())}]")
    return nn.functional.one_hot(lab, parts).float()


class _SplitMLP(nn.Module):
    """An MLP on ``[point features, per-pair features]`` whose first layer is split in two.

    The per-pair part (code and pose) is the same for every point of a pair, so it is computed
    once per pair and broadcast: ``h_1 = W_p f_point + W_q f_pair + b``.
    """

    def __init__(self, d_point: int, d_pair: int, hidden: int, layers: int, d_out: int):
        super().__init__()
        self.point = nn.Linear(d_point, hidden)
        self.pair = nn.Linear(d_pair, hidden, bias=False) if d_pair else None
        mods: list[nn.Module] = [nn.SiLU()]
        for _ in range(max(layers - 1, 0)):
            mods += [nn.Linear(hidden, hidden), nn.SiLU()]
        mods.append(nn.Linear(hidden, d_out))
        self.rest = nn.Sequential(*mods)

    @property
    def out(self) -> nn.Linear:
        return self.rest[-1]

    def forward(self, point_h: torch.Tensor, pair: torch.Tensor | None) -> torch.Tensor:
        """``point_h`` (..., N, H) from :meth:`point`, ``pair`` (..., Dq) -> (..., N, d_out)."""
        h = point_h if self.pair is None or pair is None else point_h + self.pair(pair)[..., None, :]
        if torch.is_grad_enabled():
            return self.rest(h)
        return _infer_rest(self.rest, h, owned=h is not point_h)

    @torch.no_grad()
    def infer(self, point_features: torch.Tensor, pair: torch.Tensor | None) -> torch.Tensor:
        """The same numbers as ``self(self.point(f), pair)`` for T pairs, without autograd.

        The pair term is folded into the first layer's bias (one ``addmm`` per pair instead of a
        GEMM plus a broadcast add), and the SiLUs run in place (:func:`_infer_rest`).

        Parameters
        ----------
        point_features : (N, d_point) float32 point features, shared by the pairs.
        pair : (T, d_pair) float32 per-pair features, or None.

        Returns
        -------
        (T, N, d_out) float32 (T = 1 without ``pair``).
        """
        w = self.point.weight.t()
        if self.pair is None or pair is None:
            h = torch.addmm(self.point.bias, point_features, w)[None]
        else:
            bias = self.point.bias + self.pair(pair)  # (T, H)
            h = point_features.new_empty(len(bias), len(point_features), len(self.point.bias))
            for t, b in enumerate(bias):
                torch.addmm(b, point_features, w, out=h[t])
        return _infer_rest(self.rest, h, owned=True)


def _infer_rest(rest: nn.Sequential, h: torch.Tensor, owned: bool) -> torch.Tensor:
    """``rest(h)`` for inference: each Linear one ``addmm`` over the flattened points, each SiLU in
    place on a buffer this call owns (``owned``: ``h`` itself may be overwritten).

    These layers are narrow (128 wide), so the activations and the bias copies, not the GEMMs,
    bounded ``deform``; this path is faster (docs/design_notes.md, "Pose deformation: inference
    speed"), with the same numbers as ``rest(h)`` up to float round-off (tested).
    """
    for mod in rest:
        if isinstance(mod, nn.Linear):
            flat = torch.addmm(mod.bias, h.reshape(-1, h.shape[-1]), mod.weight.t())
            h, owned = flat.reshape(*h.shape[:-1], -1), True
        elif isinstance(mod, nn.SiLU):
            h, owned = nn.functional.silu(h, inplace=owned), True
        else:
            h, owned = mod(h), True
    return h


def _zero_(layer: nn.Linear, bias=None) -> None:
    with torch.no_grad():
        layer.weight.zero_()
        if bias is None:
            layer.bias.zero_()
        else:
            layer.bias.copy_(bias)


@dataclass
class DeformOutput:
    """``M``'s offset and, for the ``"parts"`` head, its pieces.

    Attributes
    ----------
    offset : (B, N, 3) float predicted offsets (normalised frame).
    weights : (B, N, K) float part weights, or None (``"mlp"`` head).
    transforms : B x K :class:`PartTransforms`, or None.
    residual : (B, N, 3) float residual ``r``, or None.
    """

    offset: torch.Tensor
    weights: torch.Tensor | None = None
    transforms: PartTransforms | None = None
    residual: torch.Tensor | None = None


@dataclass
class PointTerms:
    """The pose-independent part of ``M`` at N points: reused for every pose of a clip."""

    x: torch.Tensor  # (B, N, 3)
    hidden: torch.Tensor  # (B, N, H): first-layer point term of the residual / mlp net
    weights: torch.Tensor | None  # (B, N, K)


class PoseDeformation(nn.Module):
    """The pose deformation module ``M(x, s, m) -> dx`` (see the module docstring).

    Parameters
    ----------
    config : sizes and switches.
    pose_prior : the pose prior whose decoder computes the pose features (needed when
        ``config.pose_input != "code"``); a frozen copy is kept inside, so the checkpoint is
        self-contained and ``M`` always reads the decoder its codes come from.
    """

    def __init__(self, config: PoseDeformConfig = PoseDeformConfig(), pose_prior: PosePrior | None = None):
        super().__init__()
        c = self.config = config
        self.pose_prior: PosePrior | None = None
        if c.needs_pose_prior:
            if pose_prior is None:
                raise ValueError(f"pose_input={c.pose_input!r} needs the pose prior")
            if pose_prior.cfg.latent_dim != c.pose_dim:
                raise ValueError(f"pose prior latent {pose_prior.cfg.latent_dim} != pose_dim {c.pose_dim}")
            if pose_prior.cfg.skeleton != c.skeleton:
                raise ValueError(
                    f"the pose prior is over the {pose_prior.cfg.skeleton!r} skeleton, the module's config "
                    f"over {c.skeleton!r}"
                )
            self.pose_prior = copy.deepcopy(pose_prior).eval()
            for p in self.pose_prior.parameters():
                p.requires_grad_(False)
        d_pair = c.code_dim + c.pose_feature_dim
        if c.head == "mlp":
            self.net = _SplitMLP(c.point_dim, d_pair, c.mlp_hidden, c.mlp_layers, 3)
            _zero_(self.net.out)
            return
        K = c.num_parts
        self.transform_net = self.pivot = None
        if c.kinematic:
            # The rotations are the pose's own, exact; only where the joints sit is estimated, from
            # the blend weights over the character's surface (zptlib.models.joints). Zero until fitted
            # (zptlib.models.joints' command line): every joint at the origin.
            self.register_buffer(
                "joint_regressor", torch.zeros(feature_dim(K) + 1, 3 * K, dtype=torch.float64)
            )
        else:
            self.transform_net = mlp(d_pair, c.transform_hidden, c.transform_layers, K * 9)
            # Identity rotations (6D = first two columns of I) and zero translations at start.
            ident = torch.tensor([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0]).repeat(K)
            _zero_(self.transform_net[-1], ident)
            # Rotations act about a per-part pivot learned from the shape (where the joint sits), so
            # an error in R_k displaces points by their distance to the pivot, not to the origin.
            self.pivot = nn.Linear(c.code_dim, K * 3)
            _zero_(self.pivot)
        self.assign = (
            _SplitMLP(c.point_dim, c.code_dim, c.assign_hidden, c.assign_layers, K)
            if c.part_source == "learned"
            else None
        )
        self.residual = None
        if c.residual:
            self.residual = _SplitMLP(c.point_dim, d_pair, c.residual_hidden, c.residual_layers, 3)
            _zero_(self.residual.out)

    def trainable_parameters(self) -> list[nn.Parameter]:
        """The parameters to optimise (the pose prior copy is frozen)."""
        return [p for p in self.parameters() if p.requires_grad]

    # -- inputs ---------------------------------------------------------------------------------

    def point_features(self, x: torch.Tensor, features: ShapeFeatures | None = None) -> torch.Tensor:
        """``[gamma(x), z(x), e]``: x (B, N, 3) -> (B, N, point_dim)."""
        c = self.config
        feats = [fourier_features(x, c.fourier_octaves)]
        for use, name in ((c.use_local, "local"), (c.use_embedding, "embedding")):
            if use:
                f = None if features is None else getattr(features, name)
                if f is None:
                    raise ValueError(f"this pose module reads the shape module's {name}: pass features")
                feats.append(f)
        return torch.cat(feats, dim=-1)

    def pose_features(self, pose_code: torch.Tensor, poses=None) -> torch.Tensor:
        """``m`` and (``pose_input``) the 6D of its decoded rotations: (B, 32) -> (B, pose_feature_dim).

        ``poses`` : (B, J, 3) float axis-angle joint rotations to use instead of the decoding of
        ``m`` -- the source's own rotations (``PoseFit.measured_poses``, a motion's frames), which
        the prior's 32 numbers only approximate. ``kinematic`` modules only: a learned transform net
        was trained on decoded rotations.
        """
        skel = self.config.skel
        if poses is not None:
            if not self.config.kinematic:
                raise ValueError("only a kinematic pose module takes the source's rotations (poses=)")
            aa = torch.as_tensor(np.asarray(poses), dtype=torch.float32)
            if aa.shape != (len(pose_code), len(skel.parents), 3):
                raise ValueError(
                    f"poses must have shape ({len(pose_code)}, {len(skel.parents)}, 3), got {tuple(aa.shape)}"
                )
            rot = lbs.axis_angle_to_matrix(aa.reshape(-1, 3)).reshape(*aa.shape[:2], 3, 3)
        elif self.pose_prior is None:
            return pose_code
        else:
            # The decoder's weights are frozen, but a gradient still reaches m if m asks for one.
            rot = self.pose_prior.decode_rotmats(pose_code)
        if self.config.pose_input == "code+global":  # always so for a kinematic module
            rot = lbs.joint_chain(rot, rot.new_zeros(skel.num_joints, 3), skel.parents)[1]
        return torch.cat([pose_code, lbs.rotation_6d(rot).flatten(1)], dim=-1)

    # -- pieces ---------------------------------------------------------------------------------

    def transforms(self, code: torch.Tensor, pose_code: torch.Tensor, joints=None) -> PartTransforms:
        """The per-part rigid transforms ``T(s, m)`` of the ``"parts"`` head: (B, d), (B, 32) -> B x K
        (``kinematic``: about the rest ``joints``, (K, 3) or (B, K, 3), unit-height frame)."""
        if self.config.head != "parts":
            raise ValueError("the 'mlp' head has no part transforms")
        return self._transforms(code, self.pose_features(pose_code), joints)

    def transform_modules(self) -> list[nn.Module]:
        """The sub-nets that make the ``"parts"`` head's transforms: the transform net and the
        pivots, or (``kinematic``) the joint net."""
        if self.config.head != "parts" or self.config.kinematic:
            return []  # the kinematic head's transforms have no parameters
        return [self.transform_net, self.pivot]

    @torch.no_grad()
    def estimate_joints(
        self, x: torch.Tensor, masses, code: torch.Tensor, features: ShapeFeatures | None = None
    ) -> torch.Tensor:
        """Rest joints of one character from the blend weights over its surface (:mod:`zptlib.models.joints`).

        Parameters
        ----------
        x : (N, 3) float32 surface points (the mesh's vertices or uniform samples), unit-height frame.
        masses : (N,) float area of every point (:func:`zptlib.models.joints.point_masses`; equal for
            uniform samples).
        code : (d,) float32 shape code.
        features : the shape module's reads at ``x`` (batch of one), when the config uses them.

        Returns
        -------
        (K, 3) float32 joints, unit-height frame.
        """
        if not self.config.kinematic:
            raise ValueError("only a kinematic pose module estimates joints")
        return self.joints_from_weights(
            x, self.part_weights(x[None], code.reshape(1, -1), features)[0], masses
        )

    @torch.no_grad()
    def joints_from_weights(self, x: torch.Tensor, weights: torch.Tensor, masses) -> torch.Tensor:
        """:meth:`estimate_joints` from blend weights already computed: (N, 3), (N, K), (N,) -> (K, 3) float32."""
        f = centroid_features(x, weights, torch.as_tensor(masses), self.config.skel.parents)
        return predict_joints(self.joint_regressor, f).float()

    def _transforms(self, code: torch.Tensor, pose_feats: torch.Tensor, joints=None) -> PartTransforms:
        B, K = code.shape[0], self.config.num_parts
        if self.config.kinematic:
            if joints is None:
                raise ValueError(
                    "a kinematic pose module needs the character's rest joints: pass joints "
                    "(PoseDeformation.estimate_joints), or faces to deform"
                )
            J = torch.as_tensor(joints, dtype=code.dtype)
            J = J.expand(B, K, 3) if J.ndim == 2 else J
            # pose_feats = [m, 6D of the global rotations] ("code+global"): the rotations back.
            R = rotation_from_6d(pose_feats[:, self.config.pose_dim :].reshape(B, K, 6))
            return kinematic_transforms(J, R, self.config.skel.parents)
        out = self.transform_net(torch.cat([code, pose_feats], dim=-1)).reshape(B, K, 9)
        R = rotation_from_6d(out[..., :6])
        c = self.pivot(code).reshape(B, K, 3)
        t = out[..., 6:] + c - (R @ c[..., None])[..., 0]
        return PartTransforms(R, t)

    def part_weights(
        self, x: torch.Tensor, code: torch.Tensor, features: ShapeFeatures | None = None, labels=None
    ) -> torch.Tensor:
        """Blend weights ``w(x)`` of the ``"parts"`` head: (B, N, 3), (B, d) -> (B, N, K), rows sum to 1."""
        return self._point_terms(x, code, features, labels).weights

    def _point_net(self) -> _SplitMLP | None:
        """The net run at every point for every pose: the ``"mlp"`` head or the residual."""
        return self.net if self.config.head == "mlp" else self.residual

    def _needs_point_features(self) -> bool:
        return self._point_net() is not None or self.config.part_source == "learned"

    def _weights(self, x, code, features, labels, pf) -> torch.Tensor | None:
        """Part weights (B, N, K) of the ``"parts"`` head (None for ``"mlp"``); ``pf`` the point features."""
        c = self.config
        if c.head != "parts":
            return None
        if c.part_source == "labels":
            return _one_hot_parts(labels, x.shape[:2], c.num_parts)
        if c.part_source == "shape":
            if features is None or features.part_logits is None:
                raise ValueError("part_source='shape' needs the shape module's part logits: pass features")
            if features.part_logits.shape[-1] != c.num_parts:
                raise ValueError(f"{features.part_logits.shape[-1]} part logits for num_parts={c.num_parts}")
            return torch.softmax(features.part_logits, dim=-1)
        return torch.softmax(self.assign(self.assign.point(pf), code), dim=-1)

    def _point_terms(self, x, code, features, labels=None) -> PointTerms:
        net = self._point_net()
        pf = self.point_features(x, features) if self._needs_point_features() else None
        weights = self._weights(x, code, features, labels, pf)
        return PointTerms(x, None if net is None else net.point(pf), weights)

    @torch.no_grad()
    def _infer(
        self, x, code, features, labels, pose_feats, transforms: PartTransforms | None, weights=None
    ) -> torch.Tensor:
        """:func:`deform`'s chunk: offsets (T, N, 3) of the points ``x`` (1, N, 3) of one character
        (``code`` (1, d)) for T poses -- the numbers of :meth:`_combine` on :meth:`_point_terms`,
        through :meth:`_SplitMLP.infer`; ``weights`` (1, N, K) the part weights when already known."""
        c, net, T = self.config, self._point_net(), pose_feats.shape[0]
        need = self._needs_point_features() and (weights is None or net is not None)
        pf = self.point_features(x, features)[0] if need else None
        pair = torch.cat([code.expand(T, -1), pose_feats], dim=-1)
        if c.head == "mlp":
            return net.infer(pf, pair)
        if weights is not None:
            w = weights
        elif c.part_source == "learned":
            w = torch.softmax(self.assign.infer(pf, code), dim=-1)
        else:
            w = self._weights(x, code, features, labels, None)
        offset = blend_rigid(x.expand(T, -1, -1), w.expand(T, -1, -1), transforms) - x
        return offset if net is None else offset.add_(net.infer(pf, pair))

    def _combine(
        self, terms: PointTerms, code, pose_feats, transforms: PartTransforms | None, joints=None
    ) -> DeformOutput:
        """Offsets of the points of ``terms`` for B pairs (``terms`` broadcast over them)."""
        pair = torch.cat([code, pose_feats], dim=-1)
        if self.config.head == "mlp":
            return DeformOutput(self.net(terms.hidden, pair))
        T = self._transforms(code, pose_feats, joints) if transforms is None else transforms
        B = T.rotation.shape[0]
        x = terms.x.expand(B, -1, -1)
        w = terms.weights.expand(B, -1, -1)
        blended = blend_rigid(x, w, T) - x
        if self.residual is None:
            return DeformOutput(blended, w, T, None)
        r = self.residual(terms.hidden, pair)
        return DeformOutput(blended + r, w, T, r)

    # -- forward --------------------------------------------------------------------------------

    def decompose(
        self,
        x: torch.Tensor,
        code: torch.Tensor,
        pose_code: torch.Tensor,
        *,
        features: ShapeFeatures | None = None,
        transforms: PartTransforms | None = None,
        labels: torch.Tensor | None = None,
        joints: torch.Tensor | None = None,
    ) -> DeformOutput:
        """Like :meth:`forward`, with the ``"parts"`` head's pieces (weights, transforms, residual)."""
        if x.ndim != 3 or x.shape[-1] != 3:
            raise ValueError(f"x must have shape (B, N, 3), got {tuple(x.shape)}")
        B = x.shape[0]
        if code.shape != (B, self.config.code_dim):
            raise ValueError(f"code must have shape ({B}, {self.config.code_dim}), got {tuple(code.shape)}")
        if pose_code.shape != (B, self.config.pose_dim):
            raise ValueError(
                f"pose_code must have shape ({B}, {self.config.pose_dim}), got {tuple(pose_code.shape)}"
            )
        terms = self._point_terms(x, code, features, labels)
        return self._combine(terms, code, self.pose_features(pose_code), transforms, joints)

    def forward(
        self,
        x: torch.Tensor,
        code: torch.Tensor,
        pose_code: torch.Tensor,
        *,
        features: ShapeFeatures | None = None,
        transforms: PartTransforms | None = None,
        labels: torch.Tensor | None = None,
        joints: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Offsets of rest-pose surface points towards the pose.

        Parameters
        ----------
        x : (B, N, 3) float32 rest points, normalised frame (:func:`zptlib.models.shape.normalize_points`).
        code : (B, d) float32 shape codes ``s``.
        pose_code : (B, 32) float32 pose codes ``m``.
        features : the shape module's reads at ``x`` (:func:`shape_features`), when the config uses them.
        transforms : B x K part transforms to use instead of ``T(s, m)`` (``"parts"`` head; for
            tests and for inspecting the head).
        labels : (B, N) int64 part label of every point (``part_source="labels"`` only).
        joints : (K, 3) or (B, K, 3) float32 rest joints, unit-height frame (``kinematic`` only:
            :meth:`estimate_joints` of the character).

        Returns
        -------
        (B, N, 3) float32 offsets ``dx^`` (normalised frame: multiply by the height for metres).
        """
        return self.decompose(
            x, code, pose_code, features=features, transforms=transforms, labels=labels, joints=joints
        ).offset


# --------------------------------------------------------------------------------------------------
# Deforming a whole mesh
# --------------------------------------------------------------------------------------------------


@torch.no_grad()
def deform(model: PoseDeformation, vertices, code, pose_code, *, height: float | None = None,
           shape_model=None, local=None, labels=None, faces=None, joints=None, poses=None,
           chunk: int = 2048):  # fmt: skip
    """Deform every vertex of a rest mesh to one or more poses: ``M`` in chunks of vertices.

    The pose-independent work (point features, shape-module reads, part weights) is done once per
    chunk and shared by all poses; there is no per-vertex Python loop, and the result does not
    depend on ``chunk`` (up to float round-off).

    Parameters
    ----------
    model : the pose deformation module.
    vertices : (V, 3) float rest vertices in canonical metres (numpy or torch).
    code : (d,) float shape code ``s``.
    pose_code : (32,) or (T, 32) float pose code(s) ``m``.
    height : rest height ``h`` used to normalise (default: the Y extent of ``vertices``, as in
        training).
    shape_model : the shape module, when ``model`` reads it (``use_local``, ``use_embedding``,
        ``part_source="shape"``).
    local : (C, R, R, R) float local grid of the character (default: the shape module's mean
        grid ``local_mean``; ignored without local codes).
    labels : (V,) int part label of every vertex (``part_source="labels"``: the part-level
        baseline; for example :func:`zptlib.fitting.shape_fit.predict_parts`'s labels).
    faces : (F, 3) int triangles of the mesh: a ``kinematic`` module weighs every vertex by its
        area when it estimates the rest joints (:meth:`PoseDeformation.estimate_joints`); without
        them every vertex counts the same, which a mesh of very uneven density biases.
    joints : (K, 3) float rest joints in canonical metres, to use instead of estimating them
        (``kinematic`` only).
    poses : (J, 3) or (T, J, 3) float axis-angle joint rotations of the source, moving the joints
        instead of the rotations decoded from ``pose_code`` (``kinematic`` only;
        :meth:`PoseDeformation.pose_features`).
    chunk : vertices per chunk (memory: ``chunk x T x hidden`` floats). 2,048 keeps a chunk's
        activations in the cache (docs/design_notes.md, "Pose deformation: inference speed").

    Returns
    -------
    (V, 3) or (T, V, 3) float32 deformed vertices in metres (``vertices + h dx^``), numpy if
    ``vertices`` was numpy.
    """
    was_np = not isinstance(vertices, torch.Tensor)
    v = torch.as_tensor(np.asarray(vertices) if was_np else vertices, dtype=torch.float32)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices must have shape (V, 3), got {tuple(v.shape)}")
    if chunk < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    h = float(height) if height is not None else meshlib.height(v.numpy(), strict=False)
    s = torch.as_tensor(code, dtype=torch.float32).reshape(1, -1)
    m = torch.as_tensor(pose_code, dtype=torch.float32)
    single = m.ndim == 1
    m = m.reshape(-1, model.config.pose_dim)
    T = m.shape[0]
    cfg = model.config
    z = None
    if shape_model is not None and cfg.needs_shape_module:
        dec = _as_decoder(shape_model)
        if dec.config.local_resolution:
            if local is None:
                if not isinstance(shape_model, ShapeAutoDecoder):
                    raise ValueError("pass local (or the ShapeAutoDecoder, whose local_mean is used)")
                local = shape_model.local_mean
            z = torch.as_tensor(local, dtype=torch.float32)[None]
    was_training = model.training
    model.eval()
    try:
        x_all = normalize_points(v, h)[None]  # (1, V, 3)
        sT = s.expand(T, -1)
        if poses is not None:
            poses = np.asarray(poses, dtype=np.float32).reshape(T, -1, 3)
        pose_feats = model.pose_features(m, poses)
        # Transforms depend on (s, m) only: once per pose, not once per chunk.
        J = w_all = None
        if cfg.kinematic:
            if joints is not None:
                J = normalize_points(torch.as_tensor(np.asarray(joints), dtype=torch.float32), h)
            else:
                # The weights the joints are read from are the ones the blend uses: computed once.
                w_all = weights_chunked(model, x_all[0], s, shape_model, z, chunk)
                J = model.joints_from_weights(x_all[0], w_all, point_masses(v.numpy(), faces))
        transforms = model._transforms(sT, pose_feats, J) if cfg.head == "parts" else None
        out = torch.empty(T, len(v), 3)
        for i in range(0, len(v), chunk):
            x = x_all[:, i : i + chunk]
            feats = shape_features(shape_model, x, s, z, cfg)
            lab = None if labels is None else torch.as_tensor(np.asarray(labels))[None, i : i + chunk]
            w = None if w_all is None else w_all[None, i : i + chunk]
            out[:, i : i + chunk] = model._infer(x, s, feats, lab, pose_feats, transforms, w)
    finally:
        model.train(was_training)
    res = v[None] + h * out
    res = res[0] if single else res
    return res.numpy() if was_np else res


@torch.no_grad()
def rest_joints(model: PoseDeformation, vertices, code, *, faces=None, height: float | None = None,
                shape_model=None, local=None, chunk: int = 2048) -> np.ndarray:  # fmt: skip
    """The rest joints a ``kinematic`` module moves a character about, in canonical metres:
    :meth:`PoseDeformation.estimate_joints` over its vertices (weighted by their areas with
    ``faces``). :func:`deform` computes them itself; a caller deforming one character many times
    computes them once and passes them as ``joints``.

    Parameters are :func:`deform`'s. Returns ``(K, 3) float32``.
    """
    if not model.config.kinematic:
        raise ValueError("only a kinematic pose module has rest joints")
    v, h, x, w = _vertex_weights(model, vertices, code, height, shape_model, local, chunk)
    J = model.joints_from_weights(x, w, point_masses(v.numpy(), faces))
    return denormalize_points(J, h).numpy()


def fuses_parts(model: PoseDeformation) -> bool:
    """Whether :func:`blend_part_probabilities` reads parts off ``model``'s blend weights: a
    ``"parts"`` head with learned weights, one per joint or per part."""
    cfg = model.config
    return (
        cfg.head == "parts"
        and cfg.part_source == "learned"
        and cfg.num_parts in (cfg.skel.num_joints, cfg.skel.num_parts)
    )


@torch.no_grad()
def blend_part_probabilities(model: PoseDeformation, vertices, code, *, height: float | None = None,
                             shape_model=None, local=None, chunk: int = 2048) -> np.ndarray:  # fmt: skip
    """``M``'s blend weights of every vertex summed over the bones of each part: a second part
    predictor beside the shape module's ``P`` (:func:`zptlib.fitting.shape_fit.predict_parts` ``fuse=``).

    The weights ``w(x, s)`` of the ``"parts"`` head were trained towards the training rigs' own
    skinning weights (humans and stylized characters), from the same shape code as ``P``, but by
    another network with another loss: where one misplaces a part border the other often does not.

    Parameters are :func:`deform`'s. Returns ``(V, P) float64`` rows summing to 1, ``P`` the parts
    of the module's skeleton (its ``joint_to_part`` when it has one weight per joint).
    """
    cfg = model.config
    if not fuses_parts(model):
        raise ValueError(
            "only a 'parts' head with learned weights, one per joint or per part, predicts parts "
            f"(head={cfg.head!r}, part_source={cfg.part_source!r}, num_parts={cfg.num_parts})"
        )
    skel = cfg.skel
    w = _vertex_weights(model, vertices, code, height, shape_model, local, chunk)[3].double().numpy()
    if cfg.num_parts == skel.num_parts:
        return w
    q = np.zeros((len(w), skel.num_parts))
    np.add.at(q.T, skel.joint_to_part, w.T)
    return q


def _vertex_weights(model, vertices, code, height, shape_model, local, chunk: int):
    """The vertices as a tensor, their height, normalised points and blend weights (V, K)."""
    v = torch.as_tensor(np.asarray(vertices), dtype=torch.float32)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices must have shape (V, 3), got {tuple(v.shape)}")
    h = float(height) if height is not None else meshlib.height(v.numpy(), strict=False)
    s = torch.as_tensor(code, dtype=torch.float32).reshape(1, -1)
    z = None
    if (
        shape_model is not None
        and model.config.needs_shape_module
        and _as_decoder(shape_model).config.local_resolution
    ):
        z = torch.as_tensor(shape_model.local_mean if local is None else local, dtype=torch.float32)[None]
    x = normalize_points(v, h)
    return v, h, x, weights_chunked(model, x, s, shape_model, z, chunk)


def weights_chunked(model, x, s, shape_model, z, chunk: int) -> torch.Tensor:
    """Blend weights (N, K) of the points ``x`` (N, 3), in chunks of points."""
    return torch.cat([
        model.part_weights(x[None, i : i + chunk], s, shape_features(shape_model, x[None, i : i + chunk], s, z,
                                                                     model.config))[0]
        for i in range(0, len(x), chunk)
    ])  # fmt: skip


# --------------------------------------------------------------------------------------------------
# Checkpoints
# --------------------------------------------------------------------------------------------------


#: The committed module under ``checkpoints/`` (what the tables, notebooks and ``transfer`` load): the
#: kinematic head (``zptlib.train.train_joints``) on the blend weights of ``pose_transforms.pt``.
COMMITTED_CHECKPOINT = "pose_kinematic.pt"
#: Every committed pose checkpoint by the short names of the results tables and ``transfer``: ours,
#: ours with the learned transform net ``T(s, m)`` (the trained module the kinematic one is built
#: from), the paper's recipe (humans only), the pose module of the "w/o inv" ablation (the same
#: recipe on ``shape_wo_inv.pt``'s codes) and the part-level baseline (``part_source="labels"``,
#: no residual).
COMMITTED_CHECKPOINTS = {
    "ours": COMMITTED_CHECKPOINT,
    "transform net": "pose_transforms.pt",
    "paper recipe": "pose_transforms_humans.pt",
    "w/o inv": "pose_kinematic_wo_inv.pt",
    "part-level": "part_level.pt",
}


def load_pose_deform(path: str | Path, device: str | torch.device = "cpu") -> tuple[PoseDeformation, dict]:
    """Load a checkpoint written by :mod:`zptlib.train.train_pose`: ``(model in eval mode, checkpoint dict)``."""
    ckpt = ckpt_io.load_checkpoint(
        path, CHECKPOINT_KIND, device=device, hint="train one with `python -m zptlib.train.train_pose`"
    )
    cfg = ckpt_io.config_from_dict(PoseDeformConfig, ckpt["config"]["model"])
    prior = None
    if cfg.needs_pose_prior:
        sd = ckpt["state_dict"]
        prior = PosePrior(
            ckpt_io.config_from_dict(PosePriorConfig, ckpt["pose_prior_config"]),
            sd["pose_prior.rest_joints"].cpu().numpy(),
        )
    model = PoseDeformation(cfg, prior)
    model.load_state_dict(ckpt["state_dict"])
    return model.to(device).eval(), ckpt
