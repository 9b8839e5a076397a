"""Reading every built dataset: set paths, manifests and their hashes, characters with their
training samples, the human set, the motion clips and the evaluation pairs.

The dataset builders write the sets (``make data SET=<set> PRESET=fast|full``, or all of them with
``make reproduce``); this module only reads them, so the library and the trainers never import
the generators. A set that is not built yet gives a ``FileNotFoundError`` naming the command that
builds it.

Layout of a character set directory (``humans``, ``stylized-train``, ``stylized-test``,
``clothed-test``)::

    characters/<name>.npz   one Character each (rest mesh, faces, weights, joints, meta, skeleton)
    samples.npz             names (C,); surface_face (C, N), surface_bary (C, N, 3), surface_part (C, N);
                            occ_points (C, M, 3), occ_inside (C, M), occ_part (C, M)
    manifest.json           set, preset, seed, config, source hash, counts, versions, files

``surface_part`` / ``occ_part`` come from each character's own rig (argmax skinning weight through
the parts table; ``occ_part`` is the part of the nearest vertex).

Layout of ``eval-pairs/``::

    source.npz                   motion_names (M,), frame_index (M, F), poses (M, F, 21, 3),
                                 transl (M, F, 3), source_vertices (M, F, Vs, 3) float32
    source_character.npz         the average human in rest pose (Character)
    <set>.npz                    character_names (C,), the same selection keys, check_index (C, 64),
                                 gt_check (C, M, F, 64, 3) float32 (64 fixed vertices per character),
                                 gt_vertices_<c> (M, F, V_c, 3) float32 when the set fits the budget
    characters/<set>/<name>.npz  the rest characters, exactly as used for the ground truth

When a set's posed vertices were too large to store, :class:`EvalPairs` regenerates the ground
truth by the same exact LBS on load and checks it against ``gt_check``.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np

from zptlib import REPO_ROOT
from zptlib.core.character import Character
from zptlib.core.pose import Motion, pose_all
from zptlib.core.presets import preset_name

#: Where every built set lives: ``data/<preset>/<set>/``.
DATA_ROOT = REPO_ROOT / "data"
#: Keys of a character set's ``samples.npz`` (besides ``names``).
SAMPLE_KEYS = ("surface_face", "surface_bary", "surface_part", "occ_points", "occ_inside", "occ_part")
#: Test sets with evaluation pairs. ``humans-test`` are unseen human identities (drawn for the
#: eval-pairs set only, as many as ``clothed-test``), posed by the 28 held-out test motions.
TEST_SETS = ("stylized-test", "clothed-test", "humans-test")
#: Vertices per character kept in ``gt_check`` of the evaluation pairs.
N_CHECK = 64
#: Largest regenerated-vs-stored ground-truth difference accepted on load (metres).
GT_CHECK_TOLERANCE = 1e-4


# ---------------------------------------------------------------------------------------------
# Paths and manifests
# ---------------------------------------------------------------------------------------------


def set_dir(name: str, preset: str | None = None) -> Path:
    """``data/<preset>/<set>``."""
    return DATA_ROOT / preset_name(preset) / name


def manifest_hash(manifest: dict) -> str:
    """Content hash of a manifest, without what varies from build to build: what a checkpoint records.

    Left out: ``build_seconds``, ``built_at``, ``workers`` (the processes that built the set,
    which do not change its content) and the timing entries of ``counts`` (keys containing
    ``seconds``, e.g. the stylized sets' ``stylize_seconds_mean``)."""
    keep = {k: v for k, v in manifest.items() if k not in ("build_seconds", "built_at", "workers")}
    if isinstance(keep.get("counts"), dict):
        keep["counts"] = {k: v for k, v in keep["counts"].items() if "seconds" not in k}
    return hashlib.sha256(json.dumps(keep, sort_keys=True).encode()).hexdigest()[:16]


def _build_hint(name: str, preset: str | None) -> str:
    return f"build it with `make data SET={name} PRESET={preset_name(preset)}`"


def load_manifest(name: str, preset: str | None = None) -> dict:
    """The manifest of a built set; a clear error if it was not built."""
    path = set_dir(name, preset) / "manifest.json"
    if not path.exists():
        raise FileNotFoundError(
            f"dataset {name!r} ({preset_name(preset)}) is not built: {_build_hint(name, preset)}"
        )
    return json.loads(path.read_text())


# ---------------------------------------------------------------------------------------------
# Character sets
# ---------------------------------------------------------------------------------------------


@dataclass
class CharacterSet:
    """A loaded character set (unpacks as ``characters, samples, manifest``).

    Attributes
    ----------
    characters : the rest characters, in ``samples["names"]`` order.
    samples : the arrays of ``samples.npz`` (see the module docstring), or None.
    manifest : the set's manifest.
    """

    characters: list[Character]
    samples: dict[str, np.ndarray] | None
    manifest: dict

    def __iter__(self):
        return iter((self.characters, self.samples, self.manifest))


def load_character_set(name: str, preset: str | None = None, *, samples: bool = True) -> CharacterSet:
    """Load a built character set.

    Parameters
    ----------
    name : set name, e.g. ``"humans"``, ``"stylized-test"``.
    preset : ``"fast"`` or ``"full"`` (default: the preset in force).
    samples : also load ``samples.npz``.
    """
    manifest = load_manifest(name, preset)
    d = set_dir(name, preset)
    smp = None
    if samples and (d / "samples.npz").exists():
        with np.load(d / "samples.npz") as z:
            smp = {k: z[k] for k in z.files}
        names = [str(n) for n in smp["names"]]
    else:
        names = sorted(p.stem for p in (d / "characters").glob("*.npz"))
    chars = [Character.load(d / "characters" / f"{n}.npz") for n in names]
    return CharacterSet(chars, smp, manifest)


@dataclass
class HumanSet:
    """The training humans: the character set plus ``poses (H, P, J, 3)`` axis-angle training poses."""

    characters: list[Character]
    samples: dict[str, np.ndarray]
    poses: np.ndarray
    manifest: dict


def load_human_set(preset: str | None = None) -> HumanSet:
    """Load the built human set of a preset."""
    chars, samples, manifest = load_character_set("humans", preset)
    with np.load(set_dir("humans", preset) / "poses.npz") as z:
        poses = z["poses"]
    return HumanSet(chars, samples, poses, manifest)


# ---------------------------------------------------------------------------------------------
# Motions
# ---------------------------------------------------------------------------------------------


def _motions_npz(preset: str | None) -> Path:
    load_manifest("motions", preset)  # a clear error when the set is missing
    return set_dir("motions", preset) / "motions.npz"


def load_motions(preset: str | None = None) -> list[Motion]:
    """The 28 test motion clips as stored by the ``motions`` set, in their fixed order."""
    with np.load(_motions_npz(preset)) as z:
        return [
            Motion(str(n), z["poses"][s : s + k], z["transl"][s : s + k], float(z["fps"]), str(d))
            for n, d, s, k in zip(z["names"], z["descriptions"], z["start"], z["length"])
        ]


def load_motion(name: str, preset: str | None = None) -> Motion:
    """One test motion clip by name."""
    clips = {m.name: m for m in load_motions(preset)}
    if name not in clips:
        raise ValueError(f"unknown motion {name!r}; motions are {tuple(clips)}")
    return clips[name]


def load_train_motion_frames(preset: str | None = None, n_clips: int | None = None) -> np.ndarray:
    """Frames of the stored training clips (disjoint from the test motions): ``(N, J, 3) float32``.

    ``n_clips`` keeps the first clips only (the clips are drawn in a fixed order, so the first
    ``n`` are the same for every preset that stores at least ``n``)."""
    with np.load(_motions_npz(preset)) as z:
        frames = z["train_poses"]
        lengths = z["train_length"] if "train_length" in z.files else None
    if n_clips is None:
        return frames
    if lengths is None:
        raise ValueError("this motions set stores no clip lengths: rebuild it with `make data SET=motions`")
    if not 0 <= n_clips <= len(lengths):
        raise ValueError(
            f"n_clips must be in [0, {len(lengths)}] for this preset's motions set, got {n_clips}"
        )
    return frames[: int(np.sum(lengths[:n_clips]))]


# ---------------------------------------------------------------------------------------------
# Evaluation pairs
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
            if err > GT_CHECK_TOLERANCE:
                raise ValueError(
                    f"regenerated ground truth of {self.characters[c].name!r} differs from the "
                    f"stored check by {err:.2e} m: rebuild the eval-pairs set"
                )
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
                        c,
                        m,
                        k,
                        self.characters[c],
                        self.motion_names[m],
                        int(self.frame_index[m, k]),
                        self.poses[m, k],
                        self.transl[m, k],
                        self.source_vertices[m, k],
                        gt[m, k],
                    )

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
    """The evaluation pairs of a test set (one of :data:`TEST_SETS`)."""
    if set_name not in TEST_SETS:
        raise ValueError(f"unknown test set {set_name!r}; choose one of {TEST_SETS}")
    load_manifest("eval-pairs", preset)
    return read_eval_pairs(set_dir("eval-pairs", preset), set_name)
