"""Steps 2 and 3, normalise and fit: a target brought into the canonical frame, its shape code
fitted (cached on disk by the mesh's hash, :func:`fit_cached`, as is the driving avatar's,
:func:`driving_fit`) and its parts predicted: a biped
(:func:`prepare_human`, an A-pose rest raised) or an animal in the quadruped frame
(:func:`prepare_quadruped`, :func:`quadruped_canonical`)."""

from __future__ import annotations

import hashlib
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from zptlib.core import mesh as meshlib
from zptlib.core.timing import stage
from zptlib.pipeline.check import axes_of, check_biped, estimate_root, frame_from_evidence, read_target
from zptlib.pipeline.config import PreparedCharacter, TransferConfig
from zptlib.pipeline.loading import Models
from zptlib.pipeline.sources import posed_avatar, resolve_human_pose


def shape_cache_dir() -> Path:
    """Where fitted shape codes are cached: ``shape_fits`` in ``$ZPT_CACHE`` when it is set, else in the
    kit's cache directory (:func:`zptlib.core.body.cache_dir`: ``$ZPT_CACHE_DIR``, then
    ``$XDG_CACHE_HOME/zpt-kit`` or ``~/.cache/zpt-kit``), so one setting moves the shape codes and the
    average human together."""
    from zptlib.core.body import cache_dir

    # $ZPT_CACHE first: it named the shape-code cache before the kit had one directory for its caches.
    root = os.environ.get("ZPT_CACHE") or cache_dir()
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
        # Per process: two processes fitting one mesh never write the same temporary file.
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        entry = {"code": fit.code, "height": fit.height, "iterations": fit.iterations, "stopped": fit.stopped}
        if fit.local is not None:
            entry["local"] = fit.local
        torch.save(entry, tmp)
        tmp.replace(path)  # atomic: a reader never sees half a file
    return fit, key, False


def driving_fit(models: Models, seed: int, use_cache: bool = True):
    """The source avatar's shape fit (:func:`zptlib.pipeline.loading.driving_code`'s), read once per
    process and, with ``use_cache``, kept on disk with the characters' (:func:`fit_cached`): the same
    fit, bit for bit, that a new process would otherwise redo before every test-time training."""
    from zptlib.pipeline.loading import driving_code, source_avatar

    if not use_cache:
        return driving_code(models, seed)
    key = (models.shape_checkpoint, seed)
    hit = _DRIVING_FITS.get(key)
    if hit is None:
        a = source_avatar(models)
        hit = _DRIVING_FITS[key] = fit_cached(models, a.vertices, a.faces, seed, True)[0]
    return hit


# (shape checkpoint, seed) -> the source avatar's ShapeFit: driving_fit.
_DRIVING_FITS: dict = {}


@stage("preparation")
def prepare_human(target, config: TransferConfig, models: Models) -> PreparedCharacter:
    """Read, normalise, fit and segment a biped target character (steps 1-3 of :func:`transfer`).

    Parameters
    ----------
    target : a path (OBJ, PLY, STL, OFF, GLB, GLTF), a ``trimesh`` mesh or scene, or a
        ``(vertices, faces)`` pair, in any scale, up axis and placement.
    config : :class:`TransferConfig` (``up``, ``forward``, ``units``, ``max_fit_faces``, ``seed``, ``cache``).
    models : the human :class:`Models` (:func:`zptlib.pipeline.loading.load_human_models`).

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

    notes: list[str] = []
    if isinstance(target, tuple) and len(target) == 2:
        v_in, f_in = (np.asarray(a) for a in target)
        meshio.check_geometry(np.asarray(v_in, dtype=np.float64), np.asarray(f_in), "mesh")
        v_in, f_in = np.asarray(v_in, dtype=np.float64), np.asarray(f_in, dtype=np.int64)
    else:
        with stage("mesh reading"):
            loaded = meshio.load_mesh(target)
        v_in, f_in = loaded.vertices, loaded.faces
        notes += loaded.notes
        config, frame_notes = frame_from_evidence(
            config, loaded.convention,
            lambda: axes_of(meshio.to_canonical(v_in, f_in).normalisation),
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
        cached=cached, notes=notes, arm_lift=lift, skeleton=HUMAN.name,
    )  # fmt: skip


def _fit_and_segment(models: Models, vc: np.ndarray, faces: np.ndarray, config: TransferConfig):
    """The fit mesh of canonical vertices, its (cached) shape fit and its predicted parts:
    ``(fit_mesh, fit, cache key, cached, parts)``."""
    from zptlib.io import meshio
    from zptlib.models.deform_mesh import fuses_parts
    from zptlib.fitting.shape_fit import predict_parts

    fit_mesh = meshio.prepare_for_fit(vc, faces, config.max_fit_faces)
    fv, ff = fit_mesh.vertices.astype(np.float32), fit_mesh.faces
    with stage("shape fit"):
        fit, key, cached = fit_cached(models, fv, ff, config.seed, config.cache)
    # The pose module's blend weights, fused with P's, place the part borders better (predict_parts).
    fuse = models.pose_model if config.part_fusion and fuses_parts(models.pose_model) else None
    with stage("parts"):
        parts = predict_parts(models.shape_model, (fv, ff), fit, fuse=fuse).labels
    return fit_mesh, fit, key, cached, parts


def _raise_arms(
    models: Models, vc: np.ndarray, fit, lift: tuple[float, float], config: TransferConfig, faces=None
) -> np.ndarray:
    """The canonical rest with its upper arms raised by ``lift`` degrees, by the pose module
    (:func:`zptlib.pipeline.rest_pose.raise_arms_pose` as a prior code, the character's own shape fit)."""
    from zptlib.models.deform_mesh import deform
    from zptlib.models.fitted_character import FittedCharacter
    from zptlib.pipeline.rest_pose import raise_arms_pose

    src = resolve_human_pose(posed_avatar(raise_arms_pose(*lift)), prior=models.prior, seed=config.seed)
    character = FittedCharacter(vc.astype(np.float32), faces, fit.code, local=fit.local)
    raised = deform(models.pose_model, character, src.codes[0], shape_model=models.shape_model,
                    chunk=config.deform_chunk)  # fmt: skip
    return np.asarray(raised, dtype=np.float64)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / max(float(np.linalg.norm(v)), 1e-300)


def quadruped_canonical(vertices, faces, *, up: str = "auto", forward: str = "auto", seed: int = 0,
                        skeleton: str = "quadruped"):  # fmt: skip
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
    skeleton : ``"quadruped"`` or ``"creature"`` (a two-legged creature in the same frame, whose tail is
        the average creature's and whose body plan must be ``"creature"``).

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
    from zptlib.core.animal import animal
    from zptlib.pipeline.body_plan import detect_body_plan

    kind = animal(skeleton)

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
        if plan.kind != skeleton:
            raise ValueError(
                f"the mesh does not look like a standing {kind.noun} (body plan: {plan.kind}; "
                + "; ".join(plan.reasons) + "): pass --up and --forward (up=, forward=) to pose it anyway"
            )  # fmt: skip
        notes.append(f"body plan: {skeleton} (confidence {plan.confidence:.2f})")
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
    align = quadruped_alignment(q - [0.0, q[:, 1].min(), 0.0], kind.average())
    scale = 1.0 / align.character_length
    q = scale * q
    lo, hi = q.min(0), q.max(0)
    t = np.array([-(lo[0] + hi[0]) / 2, -lo[1], -scale * align.character_centre[2]])

    def name(d):
        k = int(np.argmax(np.abs(d)))
        return (
            meshio.axis_name(k, d[k]) if abs(d[k]) > 0.9996 else "(" + ", ".join(f"{x:.3f}" for x in d) + ")"
        )

    reason = f"body length {align.character_length:.4g} file units scaled to 1 m (the {skeleton} frame)"
    norm = meshio.Normalisation(scale, rot, t, name(up_dir), name(fw_dir), "rescaled", reason)
    notes.insert(0, f"up {norm.up}, forward (head) {norm.forward}, {reason}")
    return meshio.CanonicalMesh(q + t, f, norm, notes)


@stage("preparation")
def prepare_quadruped(target, config: TransferConfig, models: Models) -> PreparedCharacter:
    """:func:`prepare_human` for an animal: the quadruped frame, the quadruped shape module's
    code and parts (refined by the registered average quadruped, not the average human); the root is
    the frame's origin (the middle of the body)."""
    return prepare_animal(target, config, models, "quadruped")


@stage("preparation")
def prepare_creature(target, config: TransferConfig, models: Models) -> PreparedCharacter:
    """:func:`prepare_quadruped` for a two-legged creature (the same frame, the creature modules)."""
    return prepare_animal(target, config, models, "creature")


def prepare_animal(target, config: TransferConfig, models: Models, skeleton: str) -> PreparedCharacter:
    """The steps of :func:`prepare_quadruped` for an animal skeleton (:data:`zptlib.core.animal.ANIMALS`)."""
    from zptlib.core.animal import animal
    from zptlib.core.skeleton import get
    from zptlib.fitting.shape_fit import quadruped_parts
    from zptlib.io import meshio

    kind, skel = animal(skeleton), get(skeleton)
    with stage("mesh reading"):
        v_in, f_in, notes, convention = read_target(target)
    config, frame_notes = frame_from_evidence(
        config, convention,
        lambda: axes_of(quadruped_canonical(v_in, f_in, seed=config.seed, skeleton=skeleton).normalisation),
        lambda: meshio.mirror_asymmetry(v_in, f_in),
    )  # fmt: skip
    notes += frame_notes
    if config.units != "auto":
        notes.append(f"units ignored: a {kind.noun} is scaled to a 1 m body length")
    canon = quadruped_canonical(
        v_in, f_in, up=config.up, forward=config.forward, seed=config.seed, skeleton=skeleton
    )
    notes += canon.notes
    vc = canon.vertices
    fit_mesh = meshio.prepare_for_fit(vc, canon.faces, config.max_fit_faces)
    notes += fit_mesh.notes
    fv, ff = fit_mesh.vertices.astype(np.float32), fit_mesh.faces
    with stage("shape fit"):
        fit, key, cached = fit_cached(models, fv, ff, config.seed, config.cache)
    if cached:
        notes.append(f"shape code read from the cache ({key})")
    with stage("parts"):
        # A kinematic module's blend weights label the animal (docs/quadrupeds.md, "Parts").
        parts = quadruped_parts(
            models.shape_model,
            (fv, ff),
            fit,
            reference=models.avatar,
            fuse=models.pose_model if config.part_fusion else None,
            fuse_weight=kind.part_fuse_weight,
        )
    return PreparedCharacter(
        vertices=v_in, faces=f_in, canonical=vc.astype(np.float32), normalisation=canon.normalisation,
        fit_vertices=fv, fit_faces=ff, vertex_map=fit_mesh.vertex_map, height=meshlib.height(vc), shape_fit=fit,
        parts=fit_mesh.scatter(parts), fit_parts=parts, part_names=skel.part_names, mesh_hash=key,
        cached=cached, notes=notes, skeleton=skeleton,
    )  # fmt: skip
