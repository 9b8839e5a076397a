"""What the ``transfer`` and ``rig`` commands write for one character: a transfer's GLB, per-frame meshes,
preview and ``transfer.json`` (:func:`transfer_files`), a rig's skinned GLB and BVHs (:func:`rig_files`),
and the paths they take (:func:`output_paths`, :func:`rig_paths`). The single-file commands
(:mod:`zptlib.pipeline.cli`) and a batch's workers (:mod:`zptlib.pipeline.batch`) call them alike."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

__all__ = ["TransferFiles", "output_paths", "transfer_files", "preview_picture", "rig_paths", "rig_files"]


def output_paths(out: Path, stem: str, n: int, fmt: str, frames: bool, preview: bool) -> list[Path]:
    """The files ``zpt transfer`` writes into ``out`` for a clip of ``n`` frames (``transfer.json`` second)."""
    paths = [out / f"{stem}.glb", out / "transfer.json"] + ([out / "preview.png"] if preview else [])
    if frames and fmt != "rigged":
        paths += [out / f"frame_{i:04d}.{fmt}" for i in range(n)]
    return paths


@dataclass(frozen=True)
class TransferFiles:
    """What :func:`transfer_files` writes.

    Attributes
    ----------
    fmt : ``"obj"``, ``"ply"`` (per-frame meshes) or ``"rigged"`` (a skinned GLB, no frames).
    frames : write the per-frame meshes.
    preview : also write ``preview.png``.
    fps : frames per second of the GLB (None: the source's).
    overwrite : replace existing files (else an existing one raises ``FileExistsError``).
    """

    fmt: str = "obj"
    frames: bool = True
    preview: bool = False
    fps: float | None = None
    overwrite: bool = False


def transfer_files(target: Path, out: Path, src, stem: str, *, config, models, files: TransferFiles = TransferFiles(),
                   progress: bool = True, stages=None, prepare_lock=None):  # fmt: skip
    """Pose a character file with a resolved pose source and write what ``zpt transfer`` writes into
    ``out``: ``<stem>.glb``, the per-frame meshes, ``preview.png`` and, last, ``transfer.json``.

    Parameters
    ----------
    target : the mesh file.
    out : the output directory (created).
    src : a resolved :class:`~zptlib.pipeline.config.SourcePose`.
    stem : the GLB's name (without ``.glb``) and the ``pose`` of ``transfer.json``.
    config : the :class:`~zptlib.pipeline.config.TransferConfig` (its ``skeleton`` resolved).
    models : :func:`~zptlib.pipeline.transfer.load_models` of it.
    files : :class:`TransferFiles`, what to write.
    progress : show the posing progress bar.
    stages : a ``tqdm`` bar of the stages to advance (default: none).
    prepare_lock : a context manager held while the character is prepared (a batch's workers fit one
        character's shape code once, :mod:`zptlib.pipeline.batch`).

    Returns
    -------
    ``(written paths, TransferResult)``: the GLB first, ``transfer.json`` not listed.
    """
    from contextlib import nullcontext

    from tqdm.auto import tqdm

    from zptlib.core.timing import stage
    from zptlib.io.export import write_animated_glb, write_frames
    from zptlib.pipeline.transfer import TTT_METHODS, effective_rest_pose, prepare_character, transfer

    cfg = config
    fmt, frames, preview, fps, overwrite = files.fmt, files.frames, files.preview, files.fps, files.overwrite
    if stages is None:
        stages = tqdm(total=4, disable=True)
    stages.set_postfix_str("shape code and parts")
    t_prep = time.perf_counter()
    rigged = fmt == "rigged"
    # A rig binds the file's own rest: an A-pose is not raised first.
    rest_pose = "as-is" if rigged else effective_rest_pose(cfg, src)
    with prepare_lock if prepare_lock is not None else nullcontext():
        ch = prepare_character(target, config=replace(cfg, rest_pose=rest_pose), models=models)
    t_prep = time.perf_counter() - t_prep
    stages.update()
    stages.set_postfix_str("posing")
    fps = float(fps or src.fps)
    if rigged:
        from zptlib.pipeline.rig import posed_result, rig, rig_clip, write_rigged

        from zptlib.pipeline.rig import RigConfig

        rc = RigConfig(ttt_frames=RigConfig().ttt_frames if cfg.ttt else 0)
        with stage("rig"):
            rg = rig(ch, models=models, config=cfg, rig_config=rc, adapt_to=[src])
            clip = replace(rig_clip(rg, src, name=stem, config=cfg), fps=fps)
            res = posed_result(rg, clip, src)
    else:
        res = transfer(None, src, config=cfg, models=models, character=ch, progress=progress)
    res.timings["prepare"] = t_prep  # done above, outside transfer(), to report its stage
    res.timings["total"] += t_prep
    stages.update()
    stages.close()
    with stage("writing outputs"):
        out.mkdir(parents=True, exist_ok=True)
        if rigged:
            glb = write_rigged(out / f"{stem}.glb", rg, [clip], name=target.stem, overwrite=overwrite)
            ttt_note = "; the module adapted to the character by test-time training on the clip"
            res.notes.append(
                "rigged: our skeleton and the pose module's blend weights (4 per vertex) with the clip as an animation"
                + (ttt_note if cfg.ttt else "")
            )
        else:
            glb = write_animated_glb(out / f"{stem}.glb", res.vertices, res.faces, fps=fps, rest=ch.vertices,
                                     name=target.stem, overwrite=overwrite)  # fmt: skip
        written = [glb]
        if frames and not rigged:
            written += write_frames(out, res.vertices, res.faces, fmt=fmt, overwrite=overwrite)
        if preview:
            written.append(preview_picture(out / "preview.png", res, ch))
        summary = {
            "target": str(target), "pose": stem, "pose_kind": res.pose.kind, "frames": res.num_frames, "fps": fps,
            "vertices": int(len(res.character.vertices)), "faces": int(len(res.faces)),
            "method": cfg.method, "skeleton": cfg.skeleton, "ttt": cfg.ttt and cfg.method in TTT_METHODS,
            "format": fmt, "normalisation": {
                "scale": res.character.normalisation.scale, "up": res.character.normalisation.up,
                "forward": res.character.normalisation.forward, "unit": res.character.normalisation.unit,
            },
            "pose_fit_error": res.pose.fit_error, "timings_s": {k: round(v, 3) for k, v in res.timings.items()},
            "notes": res.notes, "files": [p.name for p in written],
        }  # fmt: skip
        (out / "transfer.json").write_text(json.dumps(summary, indent=2))
    return written, res


def rig_paths(out: Path, names, bvh: bool) -> list[Path]:
    """The files ``zpt rig`` writes: the GLB, then one ``<glb stem>_<clip>.bvh`` per clip with ``bvh``."""
    return [out] + ([out.with_name(f"{out.stem}_{n}.bvh") for n in names] if bvh else [])


def rig_files(target: Path, out: Path, sources, *, config, frames=None, bvh: bool = False, overwrite: bool = False,
              progress: bool = True, prepare_lock=None):  # fmt: skip
    """Rig a character file and write what ``zpt rig`` writes: the skinned GLB ``out`` with every
    source as an animation, then with ``bvh`` one BVH per clip (:func:`rig_paths`).

    Parameters
    ----------
    target : the mesh file.
    out : the ``.glb`` to write (its directory is created).
    sources : ``[(name, pose source)]`` (:func:`zptlib.pipeline.cli.rig_sources`; a resolved
        :class:`~zptlib.pipeline.config.SourcePose` is taken as it is).
    config : :func:`zptlib.pipeline.cli.rig_config`.
    frames : frames of every clip (a slice or indices; default all).
    bvh : also write the BVHs.
    overwrite : replace existing files.
    progress : show a progress bar.
    prepare_lock : a context manager held while the character is prepared (see :func:`transfer_files`).

    Returns
    -------
    ``(written paths, CharacterRig, clips)``.
    """
    from contextlib import nullcontext

    from tqdm.auto import tqdm

    from zptlib.io.bvh_write import write_skeletal_bvh
    from zptlib.io.rig_motion import rig_joints
    from zptlib.pipeline.config import SourcePose
    from zptlib.pipeline.rig import RigConfig, rig, rig_clip, write_rigged
    from zptlib.pipeline.transfer import detect_skeleton, load_models, prepare_character, resolve_pose

    bar = tqdm(total=2 + len(sources), desc="rig", unit="step", disable=not progress, leave=False)
    skeleton = detect_skeleton(target) if config.skeleton == "auto" else config.skeleton
    config = replace(config, skeleton=skeleton)
    models = load_models(skeleton=skeleton)
    resolved = []
    for name, pose in sources:
        if isinstance(pose, tuple):  # (source file, clip): read onto the skeleton rigged
            pose = rig_joints(*pose, skeleton=skeleton)
        if not isinstance(pose, SourcePose):
            pose = resolve_pose(pose, frames=frames, prior=models.prior, iterations=config.pose_iterations,
                                seed=config.seed)  # fmt: skip
        resolved.append((name, pose))
        bar.update()
    with prepare_lock if prepare_lock is not None else nullcontext():
        ch = prepare_character(target, config=config, models=models)
    # Test-time training adapts the module to the character on the clips' frames (config.ttt).
    rc = RigConfig(ttt_frames=RigConfig().ttt_frames if config.ttt else 0)
    rg = rig(ch, models=models, config=config, rig_config=rc, adapt_to=[p for _, p in resolved])
    bar.update(2)
    clips = [rig_clip(rg, pose, name=name, config=config) for name, pose in resolved]
    bar.close()
    out.parent.mkdir(parents=True, exist_ok=True)
    written = [write_rigged(out, rg, clips, name=target.stem, overwrite=overwrite)]
    if bvh:
        sk = rg.skeleton
        for clip, path in zip(clips, rig_paths(out, [c.name for c in clips], True)[1:]):
            written.append(
                write_skeletal_bvh(path, sk.joint_names, sk.parents, rg.joints, clip, overwrite=overwrite)
            )
    return written, rg, clips


def preview_picture(path: Path, res, ch) -> Path:
    """A picture of the clip: the rest mesh and up to six evenly spaced frames, in the canonical frame
    (Y up, front view), one shared camera; static rendering (off-screen VTK, else matplotlib)."""
    from zptlib import viz

    idx = np.unique(np.linspace(0, res.num_frames - 1, min(6, res.num_frames)).round().astype(int))
    meshes = [(ch.canonical, res.faces)] + [(res.canonical[i], res.faces) for i in idx]
    titles = ["rest"] + [f"frame {i}" for i in idx]
    viz.show_meshes(meshes, titles=titles, camera="3/4", ncols=len(meshes), frame="shared",
                    output=viz.Output(backend="static", filename=path))  # fmt: skip
    return path
