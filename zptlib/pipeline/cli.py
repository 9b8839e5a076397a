"""The kit's command line: ``python -m zptlib <command>`` (also installed as ``zpt``).

Commands
--------
``transfer TARGET``
    pose a character mesh with a motion clip, a BVH file, pose codes or joint positions; writes
    one mesh per frame and one animated GLB (morph targets, plays in Blender and three.js);
``rig TARGET``
    rig a character: our skeleton at the joints the pose module estimates, its blend weights as
    skinning weights, written as a skinned glTF with any number of clips as animations (and BVH);
``motions``
    list the built-in motion clips (``--skeleton quadruped``: the hippo test clips).

``transfer TARGET --skeleton quadruped --motion walk`` poses an animal with the quadruped modules
(``--skeleton auto`` decides by :func:`zptlib.pipeline.body_plan.detect_body_plan`).

**Batches.** A directory as TARGET is a batch (:mod:`zptlib.pipeline.batch`): every mesh file in it
(``--recursive``: and below) is posed with every ``--motion`` into ``OUT/<character>/<clip>/``
(``transfer``) or rigged into ``OUT/<character>.glb`` with all the clips (``rig``), by ``--workers N``
processes; a job whose outputs are complete and were made with the same options is skipped
(``--force`` redoes it), and
``OUT/summary.csv`` lists every job's status. A refused or failed character does not stop the batch;
the exit status is 0 when every job is done or skipped, 1 when any was refused or failed.

Errors a user can cause (a bad mesh, a missing file, an existing output, an empty TARGET directory)
are printed as one line starting with ``error:`` and exit with status 2; no traceback reaches the user.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

# Only the standard library at import time: `zpt --help` and argument errors must not wait for
# numpy, torch or the body model (issue (P)); each command imports what it runs.

__all__ = [
    "main",
    "build_parser",
    "parse_frames",
    "read_pose_file",
    "name_value",
    "transfer_config",
    "pose_and_stem",
    "rig_config",
    "rig_sources",
]

#: Exit status for errors the user can fix (bad input, existing output).
USAGE_ERROR = 2

#: The ``--method`` and ``--skeleton`` choices, spelled out here because the modules that define them
#: (:data:`zptlib.pipeline.config.METHODS`, :data:`~zptlib.pipeline.config.SKELETONS`) import torch;
#: ``tests/test_startup.py`` keeps them equal.
METHOD_CHOICES = ("ours", "paper-recipe", "part-level", "skinning")
SKELETON_CHOICES = ("human", "quadruped", "creature", "auto")


def name_value(text: str) -> tuple[str, str]:
    """``argparse`` type of a ``NAME=VALUE`` argument (``--checkpoints NAME=PATH`` of the trainers
    and benchmarks): ``(name, value)``, both non-empty; the value may itself hold ``=``."""
    name, sep, value = text.partition("=")
    if not (sep and name and value):
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return name, value


def parse_frames(text: str | None):
    """``"0:30"``, ``"0:60:2"``, ``"3"`` or ``"0,5,10"`` -> a slice or a list of ints (None: all)."""
    if text is None or text == "":
        return None
    try:
        if ":" in text:
            parts = [int(p) if p.strip() else None for p in text.split(":")]
            if len(parts) > 3:
                raise ValueError
            return slice(*parts)
        return [int(p) for p in text.split(",")]
    except ValueError:
        raise ValueError(
            f"--frames {text!r}: use START:STOP[:STEP] or a comma-separated list of frames"
        ) from None


def read_pose_file(path: str | Path):
    """A pose source from a file: what :func:`zptlib.pipeline.transfer.resolve_pose` accepts.

    - ``.bvh``: a BVH clip (returned as its path);
    - ``.npy``: pose codes ``(T, 32)`` or posed source-avatar vertices ``(T, Vs, 3)``;
    - ``.npz``: ``codes``, or ``vertices``, or ``positions`` + ``names`` (+ optional ``name_map``) of
      any biped skeleton;
    - ``.json``: ``{"names": [...], "positions": [[[x, y, z], ...], ...], "name_map": "mixamo"}``.
    """
    import numpy as np

    from zptlib.pipeline.transfer import Joints

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"pose file {str(p)!r} does not exist")
    ext = p.suffix.lower()
    if ext == ".bvh":
        return p
    try:
        if ext == ".npy":
            return np.load(p, allow_pickle=False)
        if ext == ".npz":
            with np.load(p, allow_pickle=False) as z:
                if "codes" in z:
                    return z["codes"]
                if "vertices" in z:
                    return z["vertices"]
                if "positions" in z and "names" in z:
                    nm = str(z["name_map"]) if "name_map" in z else None
                    return Joints(z["positions"], tuple(str(n) for n in z["names"]), nm)
                raise ValueError(
                    f"{p.name}: an .npz pose file needs 'codes', 'vertices' or 'positions' + 'names'"
                )
        if ext == ".json":
            d = json.loads(p.read_text())
            return Joints(np.asarray(d["positions"], dtype=np.float64), tuple(d["names"]), d.get("name_map"),
                          float(d.get("fps", 30.0)))  # fmt: skip
    except (OSError, KeyError, json.JSONDecodeError) as e:
        raise ValueError(f"cannot read pose file {p.name}: {e}") from None
    raise ValueError(f"pose file {p.name}: unsupported extension {ext!r} (use .bvh, .npy, .npz or .json)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m zptlib`` (builds without importing numpy or torch)."""
    parser = argparse.ArgumentParser(
        prog="zpt", description="zpt-kit: zero-shot pose transfer onto unrigged stylized 3D characters."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    t = sub.add_parser(
        "transfer",
        help="pose a character mesh with a motion; writes per-frame meshes and an animated GLB",
        description="Pose a character mesh (OBJ, PLY, STL, OFF, GLB, GLTF; any scale and up axis) with a "
        "motion clip, a BVH file, pose codes or joint positions. Writes DIR/frame_NNNN.<fmt>, DIR/<name>.glb "
        "and DIR/transfer.json, in the input's own frame and units. The input file is never modified.",
    )
    t.add_argument(
        "target",
        help="the character mesh file, or a directory of them: a batch of one job per character and clip, written "
        "to OUT/<character>/<clip>/ with OUT/summary.csv; exit status 1 when a job is refused or failed "
        "(zptlib.pipeline.batch)",
    )
    src = t.add_mutually_exclusive_group(required=True)
    src.add_argument(
        "--motion",
        action="append",
        help="a built-in motion clip (see `zpt motions`); repeatable with a directory TARGET",
    )
    src.add_argument(
        "--pose-file", help="a .bvh, .npy, .npz or .json pose file (see zptlib.pipeline.cli.read_pose_file)"
    )
    src.add_argument(
        "--motion-from",
        metavar="SOURCE[:CLIP]",
        help="a rigged, animated .glb/.gltf/.vrm and one of its clips: its bones turned from their own rest "
        "drive the target (any proportions, rest pose and units); without :CLIP the clips are listed",
    )
    t.add_argument("--out", required=True, help="output directory")
    t.add_argument("--frames", help="frames of the clip: START:STOP[:STEP] or 0,5,10 (default: all)")
    t.add_argument("--no-ttt", action="store_true", help="skip test-time training (faster, less accurate)")
    t.add_argument(
        "--method",
        choices=METHOD_CHOICES,
        default="ours",
        help="ours (default) or a baseline of the results tables: paper-recipe (pose module trained on humans "
        "only), part-level (one rigid transform per predicted part), skinning (the average human's weights)",
    )
    t.add_argument(
        "--force", action="store_true", help="overwrite existing output files (a batch: redo every job)"
    )
    t.add_argument(
        "--format",
        choices=("obj", "ply", "rigged"),
        default="obj",
        help="per-frame mesh format, or rigged: the GLB is the character rigged and skinned (zpt rig) with the "
        "clip as an animation instead of one morph target per frame (no per-frame meshes)",
    )
    t.add_argument("--no-frames", action="store_true", help="write only the GLB, no per-frame meshes")
    _frame_arguments(t)
    t.add_argument("--no-root-motion", action="store_true", help="keep the character on the spot")
    t.add_argument(
        "--preview", action="store_true", help="also write preview.png: the rest mesh and six frames"
    )
    t.add_argument("--fps", type=float, help="frames per second of the GLB (default: the clip's)")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--pose-checkpoint", help="a pose-deformation checkpoint (default: the committed one)")
    t.add_argument(
        "--skeleton",
        choices=SKELETON_CHOICES,
        default="human",
        help="the modules' rig: human (default), quadruped (an animal: the quadruped modules, the hippo test clips "
        "as --motion) or auto (detected from the mesh, zptlib.pipeline.body_plan)",
    )
    t.add_argument("--quiet", action="store_true", help="no progress bars")
    t.add_argument(
        "--force-biped",
        action="store_true",
        help="pose the target even if it does not look like a biped character (zptlib.pipeline.transfer.check_biped)",
    )
    t.add_argument(
        "--rest-pose",
        choices=("auto", "as-is"),
        default="auto",
        help="auto (default): raise an A-pose rest (both arms >= 25 degrees down) to the T-pose the "
        "method works from before posing; as-is: take the rest as it is (zptlib.pipeline.rest_pose)",
    )
    _batch_arguments(t)

    r = sub.add_parser(
        "rig",
        help="rig and skin a character; writes a skinned glTF with clips as animations",
        description="Rig a character mesh: our skeleton at the rest joints the pose module estimates and its blend "
        "weights as skinning weights (4 per vertex), in the input's own frame and units, written as a skinned "
        "GLB that engines animate, with each --motion / --motion-from / --pose-file as a named animation. The "
        "input file is never modified.",
    )
    r.add_argument(
        "target",
        help="the character mesh file, or a directory of them: a batch writing OUT/<character>.glb each with "
        "OUT/summary.csv; exit status 1 when a job is refused or failed (zptlib.pipeline.batch)",
    )
    r.add_argument(
        "--out", required=True, help="the .glb to write (with a directory TARGET: the output directory)"
    )
    r.add_argument("--motion", action="append", default=[], help="a built-in clip (repeatable)")
    r.add_argument(
        "--motion-from", action="append", default=[], metavar="SOURCE:CLIP",
        help="a clip of a rigged, animated .glb/.gltf/.vrm (repeatable)",
    )  # fmt: skip
    r.add_argument(
        "--pose-file", action="append", default=[], help="a .bvh, .npy, .npz or .json pose file (repeatable)"
    )
    r.add_argument("--frames", help="frames of every clip: START:STOP[:STEP] or 0,5,10 (default: all)")
    r.add_argument("--bvh", action="store_true", help="also write one BVH per clip beside the GLB")
    r.add_argument(
        "--no-ttt", action="store_true",
        help="the zero-shot weights: no test-time training on the clips' frames before reading the rig",
    )  # fmt: skip
    _frame_arguments(r)
    r.add_argument(
        "--skeleton",
        choices=SKELETON_CHOICES,
        default="human",
        help="the skeleton rigged: human (default), quadruped (an animal: the quadruped modules' 24 joints; a "
        "--motion-from clip of an animal rig drives it) or auto (detected from the mesh, zptlib.pipeline.body_plan)",
    )
    r.add_argument("--no-root-motion", action="store_true", help="keep the root on the spot")
    r.add_argument(
        "--force", action="store_true", help="overwrite existing output files (a batch: redo every job)"
    )
    r.add_argument(
        "--force-biped", action="store_true", help="rig the target even if it does not look like a biped"
    )
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--quiet", action="store_true", help="no progress bars")
    _batch_arguments(r)

    m = sub.add_parser(
        "motions", help="list the built-in motion clips", description="List the built-in motion clips."
    )
    m.add_argument(
        "--skeleton",
        choices=("human", "quadruped", "creature"),
        default="human",
        help="human, quadruped or creature clips",
    )
    return parser


def _frame_arguments(p: argparse.ArgumentParser) -> None:
    """The target's frame: ``--up``, ``--forward``, ``--units`` (each detected by default)."""
    p.add_argument("--up", default="auto", help="the file's up axis, e.g. +z (default: detected)")
    p.add_argument(
        "--forward", default="auto", help="the axis the character faces, e.g. -y (default: detected)"
    )
    p.add_argument(
        "--units", default="auto", help="metres per file unit, e.g. 0.01 for cm (default: detected)"
    )


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return n


def _batch_arguments(p: argparse.ArgumentParser) -> None:
    """The options of a directory TARGET (a batch, :mod:`zptlib.pipeline.batch`)."""
    p.add_argument(
        "--workers", type=_positive_int, default=1,
        help="with a directory TARGET: worker processes, one job each at a time (default 1)",
    )  # fmt: skip
    p.add_argument(
        "--recursive",
        action="store_true",
        help="with a directory TARGET: also the meshes in its subdirectories",
    )


def _units(text: str):
    if text == "auto":
        return "auto"
    try:
        u = float(text)
    except ValueError:
        raise ValueError(f"--units {text!r}: give metres per file unit, e.g. 0.01 for centimetres") from None
    if not u > 0:
        raise ValueError(f"--units must be positive, got {text}")
    return u


def _check_target_file(target: Path) -> None:
    if target.is_dir():
        raise IsADirectoryError(f"target {str(target)!r} is a directory, not a mesh file")
    if not target.is_file():
        raise FileNotFoundError(f"target {str(target)!r} does not exist or is not a file")


def transfer_config(args, skeleton: str):
    """The :class:`~zptlib.pipeline.config.TransferConfig` of ``zpt transfer``'s options, with
    ``skeleton`` (``"auto"`` only in a batch, where each target resolves it)."""
    from zptlib.pipeline.transfer import TransferConfig

    return TransferConfig(method=args.method, ttt=not args.no_ttt, up=args.up, forward=args.forward, units=_units(args.units),
                          root_motion=not args.no_root_motion, seed=args.seed,
                          force_biped=args.force_biped, skeleton=skeleton, rest_pose=args.rest_pose)  # fmt: skip


def pose_and_stem(motion: str | None = None, pose_file: str | None = None, motion_from: str | None = None,
                  skeleton: str | None = None):  # fmt: skip
    """The pose source of ``zpt transfer``'s ``--motion`` / ``--pose-file`` / ``--motion-from`` (one of
    them; a ``--motion-from`` without ``:CLIP`` must hold one clip) and the stem of its outputs:
    ``(pose, stem)``, the pose as :func:`zptlib.pipeline.transfer.resolve_pose` takes it. A
    ``--motion-from`` clip is read onto ``skeleton``'s joints (:func:`zptlib.io.rig_motion.rig_joints`);
    with ``skeleton`` None it stays ``(source path, clip)``, read once each target's skeleton is
    known (a batch)."""
    if motion_from:
        from zptlib.io.rig_motion import rig_joints, split_source

        source, clip = split_source(motion_from)
        stem = f"{source.stem}_{clip or 'clip'}".replace(" ", "_")
        return ((source, clip) if skeleton is None else rig_joints(source, clip, skeleton=skeleton)), stem
    if motion:
        return motion, motion
    if pose_file:
        return read_pose_file(pose_file), Path(pose_file).stem
    raise ValueError("give a pose source: --motion, --pose-file or --motion-from")


def _transfer(args) -> int:
    from tqdm.auto import tqdm

    from zptlib.pipeline.outputs import TransferFiles, output_paths, transfer_files
    from zptlib.pipeline.transfer import detect_skeleton, load_models, resolve_pose

    target = Path(args.target)
    if target.is_dir():
        return _transfer_batch(args)
    motions = args.motion or []
    if len(motions) > 1:
        raise ValueError(
            f"--motion given {len(motions)} times: several clips need a directory TARGET (a batch); "
            "for one mesh file run one transfer per clip"
        )
    _check_target_file(target)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"--out {str(out)!r} exists and is not a directory")
    frames = parse_frames(args.frames)
    skeleton = getattr(args, "skeleton", "human")
    if skeleton == "auto":
        skeleton = detect_skeleton(target)
    cfg = transfer_config(args, skeleton)
    quiet = args.quiet
    stages = tqdm(total=4, desc="transfer", unit="stage", disable=quiet, leave=False)
    stages.set_postfix_str("loading checkpoints")
    models = load_models(args.pose_checkpoint, args.method, skeleton)
    stages.update()
    if args.motion_from:
        from zptlib.io.rig_motion import list_clips, split_source

        source, clip = split_source(args.motion_from)
        if not source.is_file():
            raise FileNotFoundError(f"--motion-from {str(source)!r} does not exist")
        clips = list_clips(source)
        if clip is None and len(clips) != 1:
            stages.close()
            if not clips:
                raise ValueError(f"--motion-from {source}: the file has no animation")
            print(f"{source.name}: {len(clips)} clips; pick one with --motion-from {source}:CLIP")
            for c in clips:
                print(f"  {c.name}  ({c.duration:.2f} s, {c.frames} frames)")
            return 0
    pose, stem = pose_and_stem(motions[0] if motions else None, args.pose_file, args.motion_from, skeleton)
    stages.set_postfix_str("reading the pose")
    src = resolve_pose(pose, frames=frames, prior=models.prior, iterations=cfg.pose_iterations, seed=cfg.seed)
    paths = output_paths(out, stem, src.num_frames, args.format, not args.no_frames, args.preview)
    existing = [p for p in paths if p.exists()]
    if existing and not args.force:
        raise FileExistsError(
            f"{len(existing)} output file(s) exist already (e.g. {existing[0]}); pass --force"
        )
    if target.resolve() in {p.resolve() for p in paths}:
        raise FileExistsError("an output file would overwrite the target mesh; choose another --out")
    stages.update()
    files = TransferFiles(args.format, not args.no_frames, args.preview, args.fps, args.force)
    written, res = transfer_files(target, out, src, stem, config=cfg, models=models, files=files,
                                  progress=not quiet, stages=stages)  # fmt: skip
    for n in res.notes:
        print(f"note: {n}")
    print(f"wrote {len(written)} files to {out} ({res.num_frames} frames, {written[0].name})")
    return 0


def rig_sources(motions=(), motion_from=(), pose_files=()) -> list[tuple[str, object]]:
    """The named clips of ``zpt rig``'s ``--motion`` / ``--motion-from SOURCE:CLIP`` / ``--pose-file``
    options, in that order: ``[(name, pose source)]``, a ``--motion-from`` clip as ``(source path,
    clip name)`` (:func:`zptlib.pipeline.outputs.rig_files` reads it); the names must differ."""
    from zptlib.io.rig_motion import list_clips, split_source

    sources: list[tuple[str, object]] = [(m, m) for m in motions]
    for spec in motion_from:
        source, clip = split_source(spec)
        if not source.is_file():
            raise FileNotFoundError(f"--motion-from {str(source)!r} does not exist")
        if clip is None:
            names = [c.name for c in list_clips(source)]
            raise ValueError(f"--motion-from {spec}: name a clip as SOURCE:CLIP; its clips are {names}")
        sources.append((f"{source.stem}_{clip}", (source, clip)))
    sources += [(Path(f).stem, read_pose_file(f)) for f in pose_files]
    names = [n for n, _ in sources]
    if len(set(names)) != len(names):
        raise ValueError(f"two clips would have the same name: {names}")
    return sources


def rig_config(args):
    """The :class:`~zptlib.pipeline.config.TransferConfig` of ``zpt rig``'s options (the file's own rest)."""
    from zptlib.pipeline.transfer import TransferConfig

    return TransferConfig(up=args.up, forward=args.forward, units=_units(args.units), root_motion=not args.no_root_motion,
                          seed=args.seed, force_biped=args.force_biped, rest_pose="as-is", ttt=not args.no_ttt,
                          skeleton=getattr(args, "skeleton", "human"))  # fmt: skip


def _rig(args) -> int:
    from zptlib.pipeline.outputs import rig_files, rig_paths

    target = Path(args.target)
    if target.is_dir():
        return _rig_batch(args)
    _check_target_file(target)
    out = Path(args.out)
    if out.suffix.lower() != ".glb":
        raise ValueError(f"--out {str(out)!r}: the rig is written as a .glb file")
    frames = parse_frames(args.frames)
    sources = rig_sources(args.motion, args.motion_from, args.pose_file)
    paths = rig_paths(out, [n for n, _ in sources], args.bvh)
    existing = [p for p in paths if p.exists()]
    if existing and not args.force:
        raise FileExistsError(
            f"{len(existing)} output file(s) exist already (e.g. {existing[0]}); pass --force"
        )
    if target.resolve() in {p.resolve() for p in paths}:
        raise FileExistsError("an output file would overwrite the target mesh; choose another --out")
    cfg = rig_config(args)
    written, rg, clips = rig_files(target, out, sources, config=cfg, frames=frames, bvh=args.bvh,
                                   overwrite=args.force, progress=not args.quiet)  # fmt: skip
    for n in rg.character.notes:
        print(f"note: {n}")
    frames_total = sum(len(c.rotations) for c in clips)
    print(
        f"wrote {len(written)} files: {out} ({rg.num_joints} joints, {len(clips)} clips, {frames_total} frames)"
    )
    return 0


def _batch_out(args, root: Path) -> Path:
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise FileExistsError(
            f"--out {str(out)!r} exists and is not a directory (a directory TARGET is a batch)"
        )
    if out.resolve() == root.resolve():
        raise ValueError(f"--out {str(out)!r} is the TARGET directory: write the batch's outputs elsewhere")
    return out


def _transfer_batch(args) -> int:
    """``zpt transfer DIR``: one job per character file of DIR and clip (:mod:`zptlib.pipeline.batch`)."""
    from zptlib.io.rig_motion import list_clips, split_source
    from zptlib.pipeline import batch
    from zptlib.pipeline.transfer import list_motions

    root = Path(args.target)
    out = _batch_out(args, root)
    targets = batch.list_targets(root, recursive=args.recursive, exclude=out)
    frames = parse_frames(args.frames)
    cfg = transfer_config(args, getattr(args, "skeleton", "human"))  # "auto": resolved per character
    if args.pose_checkpoint and not Path(args.pose_checkpoint).is_file():
        raise FileNotFoundError(f"--pose-checkpoint {args.pose_checkpoint!r} does not exist")
    if args.motion and cfg.skeleton != "auto":
        known = [n for n, _ in list_motions(cfg.skeleton)]
        unknown = [m for m in args.motion if m not in known]
        if unknown:
            raise ValueError(f"unknown motion {unknown[0]!r}; motions are {tuple(known)}")
    if args.motion_from:
        source, clip = split_source(args.motion_from)
        if not source.is_file():
            raise FileNotFoundError(f"--motion-from {str(source)!r} does not exist")
        if clip is None and len(clips := list_clips(source)) != 1:
            raise ValueError(
                f"--motion-from {args.motion_from}: name a clip as SOURCE:CLIP; its clips are {[c.name for c in clips]}"
            )
    if args.motion:
        found = [pose_and_stem(m) for m in args.motion]
    else:
        found = [pose_and_stem(None, args.pose_file, args.motion_from)]
    poses = [(stem, pose) for pose, stem in found]
    names = [n for n, _ in poses]
    if len(set(names)) != len(names):
        raise ValueError(f"two clips would have the same name: {names}")
    settings = batch.TransferSettings(config=cfg, poses=tuple(poses), frames=frames, pose_checkpoint=args.pose_checkpoint,
                                      fmt=args.format, write_frames=not args.no_frames, preview=args.preview,
                                      fps=args.fps)  # fmt: skip
    return _run_batch(batch.transfer_jobs(targets, root, names, out), settings, out, args)


def _rig_batch(args) -> int:
    """``zpt rig DIR``: one job per character file of DIR, every clip in its GLB (:mod:`zptlib.pipeline.batch`)."""
    from zptlib.pipeline import batch

    root = Path(args.target)
    out = _batch_out(args, root)
    if out.suffix.lower() == ".glb":
        raise ValueError(
            f"--out {str(out)!r}: with a directory TARGET --out is a directory (one <character>.glb each)"
        )
    targets = batch.list_targets(root, recursive=args.recursive, exclude=out)
    frames = parse_frames(args.frames)
    sources = rig_sources(args.motion, args.motion_from, args.pose_file)
    settings = batch.RigSettings(config=rig_config(args), sources=tuple(sources), frames=frames, bvh=args.bvh)
    return _run_batch(batch.rig_jobs(targets, root, [n for n, _ in sources], out), settings, out, args)


def _run_batch(jobs, settings, out: Path, args) -> int:
    from zptlib.pipeline import batch

    result = batch.run_batch(jobs, settings, workers=args.workers, force=args.force, progress=not args.quiet)
    csv_path = batch.write_summary(out / "summary.csv", result.results, out)
    log = batch.write_error_log(out / "errors.log", result.results)
    for r in result.results:
        if r.status in ("refused", "failed"):
            print(
                f"{r.status}: {r.job.target} ({', '.join(r.job.clips) or 'no clip'}): {r.message}",
                file=sys.stderr,
            )
    print(f"{result.line()}; summary: {csv_path}" + (f" (tracebacks in {log})" if log else ""))
    return result.exit_status


def _motions(args) -> int:
    from zptlib.pipeline.transfer import list_motions

    for name, n in list_motions(getattr(args, "skeleton", "human")):
        print(f"{name:16s} {n:4d} frames")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return USAGE_ERROR
    try:
        return {"transfer": _transfer, "rig": _rig, "motions": _motions}[args.command](args)
    except (ValueError, FileNotFoundError, FileExistsError, IsADirectoryError, PermissionError) as e:
        print(f"error: {e}", file=sys.stderr)
        return USAGE_ERROR
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


def run() -> None:
    """The ``zpt`` console script: :func:`main`, then exit without the interpreter's last garbage
    collection of every object the run made (about 1.2 s of a warm ``zpt transfer``'s 6 s,
    ``benchmarks/bench_transfer.py``); the outputs are written and closed by then."""
    import gc

    status = main()
    gc.freeze()
    sys.exit(status)


if __name__ == "__main__":
    run()
