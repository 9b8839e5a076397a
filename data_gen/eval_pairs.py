"""Evaluation pairs: every test character x test motion frame, with its ground truth.

The paper evaluates on 19 Mixamo characters x 28 motions with ground truth from each character's
own rig (linear blend skinning), and on MGN clothed humans. Here, for each test set
(``stylized-test``, ``clothed-test``) and each selected motion frame, the set stores

- the target pose: axis-angle ``(21, 3)`` and root translation ``(3,)``,
- the source avatar (:func:`zptlib.core.body.average_human`, the paper's "marker man") posed by
  it -- what a pose-transfer method sees as the driving pose,
- the ground truth: the character posed by its own LBS rig
  (:func:`zptlib.core.pose.pose_character`).

Posed vertices are at zero root translation (the pose-deformation module predicts the body
pose, not the world position); add ``transl`` to place them in the world -- a root translation
moves every vertex by the same vector.

Selection: motions are the first ``cfg.eval_motions`` of :data:`EVAL_MOTION_ORDER` (all 28 when
0), and ``cfg.eval_frames_per_motion`` frames per clip at the centres of equal time slices,
``round((k + 1/2) / F * (T - 1))``, which skips the rest-like first and last frames.

The layout of ``data/<preset>/eval-pairs/`` and its reader are in :mod:`zptlib.io.datasets`
(:func:`~zptlib.io.datasets.load_eval_pairs`). Characters are copied into the set so that its ground
truth always matches its rest meshes. When a set's posed vertices would exceed
:data:`STORE_BUDGET_BYTES` (the full preset: about 0.5 GB for stylized-test and 1 GB for
clothed-test), only ``gt_check`` is stored and :class:`~zptlib.io.datasets.EvalPairs` regenerates
the ground truth by the same exact LBS on load, checking it against ``gt_check``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from data_gen import motions as motion_lib
from zptlib.core.body import average_human
from zptlib.core.character import Character
from zptlib.io.datasets import (
    N_CHECK,
    TEST_SETS,
    load_character_set,
    load_manifest,
    load_motions,
    manifest_hash,
)
from zptlib.core.pose import Motion, pose_all
from zptlib.core.presets import data_preset

#: A diverse order of the 28 test motions; a preset uses its first ``eval_motions``.
EVAL_MOTION_ORDER: tuple[str, ...] = (
    "walk", "jump", "wave", "squat", "kick", "throw", "dance", "sit_down", "punch", "bow",
    "climb", "crouch", "stretch", "teeter", "run", "jumping_jacks", "lunge", "toe_touch",
    "basketball_shot", "kneel", "pick_up", "clap", "side_step", "look_around", "march", "shrug",
    "hop", "torso_twist",
)  # fmt: skip
#: Largest posed-vertex array (bytes, float32) stored per test set; above it the ground truth
#: is regenerated on load.
STORE_BUDGET_BYTES = 150_000_000

assert sorted(EVAL_MOTION_ORDER) == sorted(motion_lib.TEST_MOTIONS)


def select_frames(num_frames: int, per_motion: int) -> np.ndarray:
    """Frame indices at the centres of ``per_motion`` equal time slices of a clip: ``(F,) int64``."""
    if per_motion < 1:
        raise ValueError(f"per_motion must be >= 1, got {per_motion}")
    return np.round((np.arange(per_motion) + 0.5) / per_motion * (num_frames - 1)).astype(np.int64)


def select_motions(eval_motions: int) -> tuple[str, ...]:
    """The first ``eval_motions`` of :data:`EVAL_MOTION_ORDER` (all when 0)."""
    if not 0 <= eval_motions <= len(EVAL_MOTION_ORDER):
        raise ValueError(f"eval_motions must be in [0, {len(EVAL_MOTION_ORDER)}], got {eval_motions}")
    return EVAL_MOTION_ORDER if eval_motions == 0 else EVAL_MOTION_ORDER[:eval_motions]


@dataclass
class Selection:
    """The motion frames of an evaluation set.

    Attributes
    ----------
    motion_names : (M,) motion names.
    frame_index : (M, F) int64 frame of each selected pose in its clip.
    poses : (M, F, 21, 3) float32 axis-angle.
    transl : (M, F, 3) float32 root translation (of the clip, for the average human).
    """

    motion_names: tuple[str, ...]
    frame_index: np.ndarray
    poses: np.ndarray
    transl: np.ndarray

    def arrays(self) -> dict[str, np.ndarray]:
        return {"motion_names": np.array(self.motion_names), "frame_index": self.frame_index,
                "poses": self.poses, "transl": self.transl}  # fmt: skip


def make_selection(clips: list[Motion], names: tuple[str, ...], per_motion: int) -> Selection:
    """Pick ``per_motion`` frames of each named clip (see :func:`select_frames`)."""
    by_name = {m.name: m for m in clips}
    missing = [n for n in names if n not in by_name]
    if missing:
        raise ValueError(f"motions not found: {missing}")
    idx = np.stack([select_frames(by_name[n].num_frames, per_motion) for n in names])
    poses = np.stack([by_name[n].poses[i] for n, i in zip(names, idx)]).astype(np.float32)
    transl = np.stack([by_name[n].transl[i] for n, i in zip(names, idx)]).astype(np.float32)
    return Selection(tuple(names), idx, poses, transl)


def _check_index(character: Character, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(character.num_vertices, min(N_CHECK, character.num_vertices), replace=False))


def write_source(out_dir: Path, selection: Selection, source: Character) -> dict:
    """Write ``source.npz`` and ``source_character.npz`` (the posed and rest source avatar)."""
    out_dir = Path(out_dir)
    source.save(out_dir / "source_character.npz")
    source = Character.load(out_dir / "source_character.npz")
    sv = pose_all(source, selection.poses)
    np.savez(out_dir / "source.npz", source_vertices=sv, **selection.arrays())
    return {"source_vertices": int(source.num_vertices), "source_bytes": int(sv.nbytes)}


def _eval_item(character: Character, path: Path, poses: np.ndarray, seed: int, keep: bool):
    """One item of :func:`write_eval_set`: save the character, pose the stored copy by its rig.

    Returns the checked vertex indices, their posed positions ``(M, F, n, 3)`` and the posed
    vertices ``(M, F, V, 3)`` when ``keep`` (else None)."""
    character.save(path)
    stored = Character.load(path)
    gt = pose_all(stored, poses)
    ci = _check_index(stored, seed)
    return ci, gt[:, :, ci], gt if keep else None


def write_eval_set(
    out_dir: Path,
    set_name: str,
    characters: list[Character],
    selection: Selection,
    *,
    seed: int,
    budget_bytes: int = STORE_BUDGET_BYTES,
    provenance: dict | None = None,
    workers: int = 1,
) -> dict:
    """Write ``<set_name>.npz`` and ``characters/<set_name>/`` for a list of rest characters.

    The characters are saved first and read back, so the ground truth is the LBS of exactly the
    stored rest character (weights are stored as float16). Character ``i`` takes the ``i``-th
    check-index seed drawn from ``seed`` (drawn here); ``workers`` processes pose them.

    Returns
    -------
    dict of counts: characters, pairs, whether the posed vertices are stored, their bytes.
    """
    from zptlib.core.parallel import starmap

    if not characters:
        raise ValueError(f"no characters for {set_name!r}")
    out_dir = Path(out_dir)
    cdir = out_dir / "characters" / set_name
    cdir.mkdir(parents=True, exist_ok=True)
    M, F = selection.frame_index.shape
    gt_bytes = sum(M * F * c.num_vertices * 3 * 4 for c in characters)
    keep = gt_bytes <= budget_bytes
    rng = np.random.default_rng(seed)
    args = [(c, cdir / f"{c.name}.npz", selection.poses, int(rng.integers(2**31)), keep) for c in characters]
    posed = starmap(_eval_item, args, workers=workers, desc=f"eval pairs {set_name}")
    check_index = np.zeros((len(characters), N_CHECK), dtype=np.int64)
    gt_check = np.zeros((len(characters), M, F, N_CHECK, 3), dtype=np.float32)
    arrays: dict[str, np.ndarray] = {}
    for i, (ci, check, gt) in enumerate(posed):
        check_index[i, : len(ci)] = ci
        gt_check[i, :, :, : len(ci)] = check
        if keep:
            arrays[f"gt_vertices_{i}"] = gt
    np.savez(
        out_dir / f"{set_name}.npz",
        character_names=np.array([c.name for c in characters]),
        check_index=check_index,
        gt_check=gt_check,
        gt_stored=np.array(keep),
        provenance=np.array(json.dumps(provenance or {})),
        **selection.arrays(),
        **arrays,
    )
    return {"characters": len(characters), "pairs": len(characters) * M * F, "gt_stored": bool(keep),
            "gt_bytes": int(gt_bytes)}  # fmt: skip


#: The test set of unseen human identities, drawn here (it has no character set of its own).
HUMANS_TEST = "humans-test"


def held_out_humans(n: int, seed: int) -> list[Character]:
    """``n`` Anny humans that no module trains on: the identities of seed ``seed + 1``.

    The training humans are those of seed 0 (``humans`` set, names ``human-0-*``) and the
    clothed-test bodies those of their own set's seed, so the names (``human-<seed+1>-*``) and
    the phenotypes differ from both.
    """
    from data_gen.humans import sample_humans

    return sample_humans(n, seed + 1)


def build_eval_pairs(out_dir, preset: str, seed: int, workers: int = 1) -> dict:
    """Builder of the ``eval-pairs`` set (reads the built ``motions``, ``stylized-test`` and
    ``clothed-test`` sets of the same preset; draws the unseen humans of ``humans-test``)."""
    cfg = data_preset(preset)
    out_dir = Path(out_dir)
    clips = load_motions(preset)
    selection = make_selection(clips, select_motions(cfg.eval_motions), cfg.eval_frames_per_motion)
    counts: dict = {"motions": len(selection.motion_names), "frames_per_motion": cfg.eval_frames_per_motion}
    counts.update(write_source(out_dir, selection, average_human()))
    rng = np.random.default_rng(seed)
    for set_name in TEST_SETS:
        motions_hash = manifest_hash(load_manifest("motions", preset))
        if set_name == HUMANS_TEST:
            chars = held_out_humans(cfg.n_clothed_test, seed)
            prov = {"set": set_name, "humans_seed": seed + 1, "motions_manifest_hash": motions_hash}
        else:
            chars, _, _ = load_character_set(set_name, preset, samples=False)
            prov = {"set": set_name, "manifest_hash": manifest_hash(load_manifest(set_name, preset)),
                    "motions_manifest_hash": motions_hash}  # fmt: skip
        counts[set_name] = write_eval_set(out_dir, set_name, chars, selection,
                                          seed=int(rng.integers(2**31)), provenance=prov, workers=workers)  # fmt: skip
    return counts
