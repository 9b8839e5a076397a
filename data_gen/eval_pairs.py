"""Evaluation pairs: every test character x test motion frame, with its ground truth.

The paper evaluates on 19 Mixamo characters x 28 motions with ground truth from each character's
own rig (linear blend skinning), and on MGN clothed humans. Here, for each test set
(``stylized-test``, ``clothed-test``) and each selected motion frame, the set stores

- the target pose: axis-angle ``(21, 3)`` and root translation ``(3,)``,
- the source avatar (:func:`data_gen.anny_body.average_human`, the paper's "marker man") posed by
  it -- what a pose-transfer method sees as the driving pose,
- the ground truth: the character posed by its own LBS rig
  (:func:`zptlib.pose.pose_character`).

Posed vertices are at zero root translation (the pose-deformation module predicts the body
pose, not the world position); add ``transl`` to place them in the world -- a root translation
moves every vertex by the same vector.

Selection: motions are the first ``cfg.eval_motions`` of :data:`EVAL_MOTION_ORDER` (all 28 when
0), and ``cfg.eval_frames_per_motion`` frames per clip at the centres of equal time slices,
``round((k + 1/2) / F * (T - 1))``, which skips the rest-like first and last frames.

Layout of ``data/<preset>/eval-pairs/``::

    source.npz                   motion_names (M,), frame_index (M, F), poses (M, F, 21, 3),
                                 transl (M, F, 3), source_vertices (M, F, Vs, 3) float32
    source_character.npz         the average human in rest pose (Character)
    <set>.npz                    character_names (C,), the same selection keys, check_index (C, 64),
                                 gt_check (C, M, F, 64, 3) float32 (64 fixed vertices per character),
                                 gt_vertices_<c> (M, F, V_c, 3) float32 when the set fits the budget
    characters/<set>/<name>.npz  the rest characters, exactly as used for the ground truth

Characters are copied into the set so that its ground truth always matches its rest meshes. When
a set's posed vertices would exceed :data:`STORE_BUDGET_BYTES` (the full preset: about 0.5 GB for
stylized-test and 1 GB for clothed-test), only ``gt_check`` is stored and
:class:`EvalPairs` regenerates the ground truth by the same exact LBS on load, checking it
against ``gt_check``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np
import torch

from data_gen import motions as motion_lib
from zptlib.character import Character
from zptlib.pose import pose_character

#: Test sets with evaluation pairs.
TEST_SETS = ("stylized-test", "clothed-test")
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
#: Vertices per character kept in ``gt_check`` whatever the budget.
N_CHECK = 64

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


def make_selection(clips: list[motion_lib.Motion], names: tuple[str, ...], per_motion: int) -> Selection:
    """Pick ``per_motion`` frames of each named clip (see :func:`select_frames`)."""
    by_name = {m.name: m for m in clips}
    missing = [n for n in names if n not in by_name]
    if missing:
        raise ValueError(f"motions not found: {missing}")
    idx = np.stack([select_frames(by_name[n].num_frames, per_motion) for n in names])
    poses = np.stack([by_name[n].poses[i] for n, i in zip(names, idx)]).astype(np.float32)
    transl = np.stack([by_name[n].transl[i] for n, i in zip(names, idx)]).astype(np.float32)
    return Selection(tuple(names), idx, poses, transl)


def pose_all(character: Character, poses: np.ndarray) -> np.ndarray:
    """LBS of a character in ``(M, F, 21, 3)`` poses at zero translation: ``(M, F, V, 3) float32``."""
    M, F = poses.shape[:2]
    out = np.empty((M, F, character.num_vertices, 3), dtype=np.float32)
    with torch.no_grad():
        for m in range(M):  # one clip at a time keeps the memory small
            out[m] = pose_character(character, poses[m]).vertices.numpy()
    return out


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


def write_eval_set(
    out_dir: Path,
    set_name: str,
    characters: list[Character],
    selection: Selection,
    *,
    seed: int,
    budget_bytes: int = STORE_BUDGET_BYTES,
    provenance: dict | None = None,
) -> dict:
    """Write ``<set_name>.npz`` and ``characters/<set_name>/`` for a list of rest characters.

    The characters are saved first and read back, so the ground truth is the LBS of exactly the
    stored rest character (weights are stored as float16).

    Returns
    -------
    dict of counts: characters, pairs, whether the posed vertices are stored, their bytes.
    """
    from tqdm.auto import tqdm

    if not characters:
        raise ValueError(f"no characters for {set_name!r}")
    out_dir = Path(out_dir)
    cdir = out_dir / "characters" / set_name
    cdir.mkdir(parents=True, exist_ok=True)
    M, F = selection.frame_index.shape
    stored = []
    for c in characters:
        c.save(cdir / f"{c.name}.npz")
        stored.append(Character.load(cdir / f"{c.name}.npz"))
    gt_bytes = sum(M * F * c.num_vertices * 3 * 4 for c in stored)
    keep = gt_bytes <= budget_bytes
    rng = np.random.default_rng(seed)
    check_index = np.zeros((len(stored), N_CHECK), dtype=np.int64)
    gt_check = np.zeros((len(stored), M, F, N_CHECK, 3), dtype=np.float32)
    arrays: dict[str, np.ndarray] = {}
    for i, c in enumerate(tqdm(stored, desc=f"eval pairs {set_name}", leave=False)):
        gt = pose_all(c, selection.poses)
        ci = _check_index(c, int(rng.integers(2**31)))
        check_index[i, : len(ci)] = ci
        gt_check[i, :, :, : len(ci)] = gt[:, :, ci]
        if keep:
            arrays[f"gt_vertices_{i}"] = gt
    np.savez(
        out_dir / f"{set_name}.npz",
        character_names=np.array([c.name for c in stored]),
        check_index=check_index,
        gt_check=gt_check,
        gt_stored=np.array(keep),
        provenance=np.array(json.dumps(provenance or {})),
        **selection.arrays(),
        **arrays,
    )
    return {"characters": len(stored), "pairs": len(stored) * M * F, "gt_stored": bool(keep),
            "gt_bytes": int(gt_bytes)}  # fmt: skip


def build_eval_pairs(out_dir, preset: str, seed: int) -> dict:
    """Builder of the ``eval-pairs`` set (reads the built ``motions``, ``stylized-test`` and
    ``clothed-test`` sets of the same preset)."""
    from data_gen.anny_body import average_human
    from data_gen.build import load_manifest, manifest_hash
    from data_gen.charset import load_character_set
    from zptlib.presets import data_preset

    cfg = data_preset(preset)
    out_dir = Path(out_dir)
    clips = motion_lib.load_motion_set(preset)
    selection = make_selection(clips, select_motions(cfg.eval_motions), cfg.eval_frames_per_motion)
    counts: dict = {"motions": len(selection.motion_names), "frames_per_motion": cfg.eval_frames_per_motion}
    counts.update(write_source(out_dir, selection, average_human()))
    rng = np.random.default_rng(seed)
    for set_name in TEST_SETS:
        chars, _, _ = load_character_set(set_name, preset, samples=False)
        prov = {"set": set_name, "manifest_hash": manifest_hash(load_manifest(set_name, preset)),
                "motions_manifest_hash": manifest_hash(load_manifest("motions", preset))}  # fmt: skip
        counts[set_name] = write_eval_set(out_dir, set_name, chars, selection,
                                          seed=int(rng.integers(2**31)), provenance=prov)  # fmt: skip
    return counts


# ---------------------------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------------------------


@dataclass
class EvalItem:
    """One evaluation pair: a character, a motion frame, the source avatar in it, the ground truth.

    Attributes
    ----------
    character_index, motion_index, slot : indices into :class:`EvalPairs` (``slot`` in [0, F)).
    character : the rest character.
    motion : motion name.
    frame : frame index in the clip.
    pose : (21, 3) float32 axis-angle.
    transl : (3,) float32 root translation.
    source_vertices : (Vs, 3) float32 posed source avatar (zero translation).
    gt_vertices : (V, 3) float32 ground-truth posed character (zero translation).
    """

    character_index: int
    motion_index: int
    slot: int
    character: Character
    motion: str
    frame: int
    pose: np.ndarray
    transl: np.ndarray
    source_vertices: np.ndarray
    gt_vertices: np.ndarray


@dataclass
class EvalPairs:
    """The evaluation pairs of one test set.

    Attributes
    ----------
    set_name : ``"stylized-test"`` or ``"clothed-test"`` (or a stand-in name).
    characters : C rest characters.
    source : the rest source avatar (average human).
    motion_names : (M,) motion names.
    frame_index : (M, F) int64 frame indices.
    poses : (M, F, 21, 3) float32.
    transl : (M, F, 3) float32.
    source_vertices : (M, F, Vs, 3) float32 posed source avatar.
    check_index : (C, 64) int64 checked vertices; gt_check : (C, M, F, 64, 3) float32.
    gt_stored : whether the ground truth was stored (else regenerated by LBS).
    provenance : the manifests the set was built from.
    """

    set_name: str
    characters: list[Character]
    source: Character
    motion_names: tuple[str, ...]
    frame_index: np.ndarray
    poses: np.ndarray
    transl: np.ndarray
    source_vertices: np.ndarray
    check_index: np.ndarray
    gt_check: np.ndarray
    gt_stored: bool
    provenance: dict = field(default_factory=dict)
    _gt: dict = field(default_factory=dict, repr=False)

    @property
    def num_characters(self) -> int:
        return len(self.characters)

    @property
    def character_names(self) -> list[str]:
        return [c.name for c in self.characters]

    def __len__(self) -> int:
        return self.num_characters * self.frame_index.size

    def gt_vertices(self, c: int) -> np.ndarray:
        """Ground truth of character ``c`` in every selected pose: ``(M, F, V_c, 3) float32``."""
        if not 0 <= c < self.num_characters:
            raise ValueError(f"character index {c} out of range [0, {self.num_characters})")
        if c not in self._gt:
            gt = pose_all(self.characters[c], self.poses)
            n = int(min(N_CHECK, self.characters[c].num_vertices))
            err = np.abs(gt[:, :, self.check_index[c, :n]] - self.gt_check[c, :, :, :n]).max()
            if err > 1e-4:
                raise ValueError(f"regenerated ground truth of {self.characters[c].name!r} differs from the "
                                 f"stored check by {err:.2e} m: rebuild the eval-pairs set")  # fmt: skip
            self._gt[c] = gt
        return self._gt[c]

    def items(self) -> Iterator[EvalItem]:
        """All pairs, character-major, then motion, then frame."""
        M, F = self.frame_index.shape
        for c in range(self.num_characters):
            gt = self.gt_vertices(c)
            for m in range(M):
                for k in range(F):
                    yield EvalItem(
                        c, m, k, self.characters[c], self.motion_names[m], int(self.frame_index[m, k]),
                        self.poses[m, k], self.transl[m, k], self.source_vertices[m, k], gt[m, k],
                    )  # fmt: skip

    def __iter__(self) -> Iterator[EvalItem]:
        return self.items()


def read_eval_pairs(directory: Path, set_name: str) -> EvalPairs:
    """Read one test set's pairs from an eval-pairs directory (see the module docstring)."""
    d = Path(directory)
    path = d / f"{set_name}.npz"
    if not path.exists():
        raise FileNotFoundError(f"no evaluation pairs for {set_name!r} in {d}")
    with np.load(d / "source.npz") as z:
        source_vertices = z["source_vertices"]
        src_sel = (tuple(str(n) for n in z["motion_names"]), z["frame_index"])
    with np.load(path) as z:
        names = [str(n) for n in z["character_names"]]
        gt_stored = bool(z["gt_stored"])
        ep = EvalPairs(
            set_name=set_name,
            characters=[Character.load(d / "characters" / set_name / f"{n}.npz") for n in names],
            source=Character.load(d / "source_character.npz"),
            motion_names=tuple(str(n) for n in z["motion_names"]),
            frame_index=z["frame_index"],
            poses=z["poses"],
            transl=z["transl"],
            source_vertices=source_vertices,
            check_index=z["check_index"],
            gt_check=z["gt_check"],
            gt_stored=gt_stored,
            provenance=json.loads(str(z["provenance"])),
        )
        if gt_stored:
            ep._gt = {i: z[f"gt_vertices_{i}"] for i in range(len(names))}
    if src_sel[0] != ep.motion_names or not np.array_equal(src_sel[1], ep.frame_index):
        raise ValueError(f"{path} and source.npz select different frames: rebuild the eval-pairs set")
    return ep


def load_eval_pairs(set_name: str, preset: str | None = None) -> EvalPairs:
    """The evaluation pairs of a test set (``"stylized-test"`` or ``"clothed-test"``), built on demand."""
    from data_gen.build import build, set_dir

    if set_name not in TEST_SETS:
        raise ValueError(f"unknown test set {set_name!r}; choose one of {TEST_SETS}")
    build("eval-pairs", preset, quiet=True)
    return read_eval_pairs(set_dir("eval-pairs", preset), set_name)

