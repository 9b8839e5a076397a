"""What the kit needs to pose quadrupeds (issue (H)): the average quadruped, the hippo test poses and
the quadruped checkpoints.

The animals are made by the generators, which the library never imports; what the library reads at
test time ships as two small committed files under ``zptlib/data/`` (``tests/test_quadruped.py``
checks they are what the generators make):

- ``average_quadruped.npz``: the quadruped pose prior's avatar (the generator's
  ``average_quadruped()``, every parameter at the mean of the four training families), the source
  animal of pose codes as the average human is for humans;
- ``quadruped_test_poses.npz``: the 500 quadruped test poses (``quadruped_test_poses(500, 0)``): the
  403 frames of the seven hippo test clips (:data:`CLIPS`) in clip order, then 97 sampled poses;
  ``source`` names the clip of each pose (``"sampled"`` for the others) and ``frame`` its frame.

Frame and scale are docs/quadrupeds.md's: metres, Y up, head at +z, feet on y = 0, **body length
1 m** (nose-to-rump extent along z, tail excluded: :func:`body_length`).
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from zptlib import REPO_ROOT

__all__ = ["AVATAR_FILE", "TEST_POSES_FILE", "CLIPS", "POSE_CHECKPOINT", "TRANSFORMS_CHECKPOINT", "PART_LEVEL_CHECKPOINT", "PART_FUSE_WEIGHT",
           "SHAPE_CHECKPOINT", "CHECKPOINT_ENV",
           "TRAIN_COMMANDS", "average_quadruped", "QuadrupedPoses", "quadruped_test_poses", "clip_poses", "body_length",
           "tail_mask", "pose_checkpoint", "checked_pose_checkpoint", "read_test_poses", "clip_frames"]  # fmt: skip

_DATA = Path(__file__).resolve().parents[1] / "data"
#: The average quadruped (:func:`average_quadruped`).
AVATAR_FILE = _DATA / "average_quadruped.npz"
#: The 500 quadruped test poses (:func:`quadruped_test_poses`).
TEST_POSES_FILE = _DATA / "quadruped_test_poses.npz"
#: The named hippo test clips, in the order of the test poses.
CLIPS = ("walk", "trot", "gallop", "sit", "lie_down", "head_turn", "tail_wag")
#: The quadruped modules under ``checkpoints/`` (trained by :data:`TRAIN_COMMANDS`).
POSE_CHECKPOINT = "pose_kinematic_quadruped.pt"
#: The quadruped pose module with the learned transform net (one rigid transform per part from the
#: pose and shape codes, the paper's recipe of the pose module): Tab. 3's "learned transforms" rows
#: when :data:`POSE_CHECKPOINT` is another module.
TRANSFORMS_CHECKPOINT = "pose_deform_quadruped_stylized.pt"
#: The quadruped part-level network (Tab. 3's "part-level network", the method ``"part-level"`` for
#: animals): one rigid transform per rig part, trained like ``checkpoints/part_level.pt``.
PART_LEVEL_CHECKPOINT = "part_level_quadruped_stylized.pt"
SHAPE_CHECKPOINT = "shape_quadruped_stylized.pt"
#: An animal's parts fuse the shape module's ``P`` with a kinematic pose module's blend weights as
#: ``p ~ P^(1-w) q^w`` (:func:`zptlib.fitting.shape_fit.predict_parts`); ``w = 1``: the weights alone,
#: chosen on validation (``quadruped-val`` fine parts 80.2 % with ``P`` alone, 87.0 % at 1/2, 92.6 %
#: at 1; real-val's animals, coarse, 62.8, 65.9 and 68.6 %; docs/quadrupeds.md).
PART_FUSE_WEIGHT = 1.0
#: An environment variable naming another quadruped pose checkpoint (its config names its shape
#: module): for trying a tiny module before the full one is trained; unset for the real tables.
CHECKPOINT_ENV = "ZPT_QUADRUPED_POSE_CHECKPOINT"
#: How the quadruped checkpoints are made (docs/quadrupeds.md, "Data sets and training").
TRAIN_COMMANDS = (
    "make data SET=quadrupeds PRESET=full",
    "make data SET=quadruped-stylized PRESET=full",
    "python -m zptlib.train.train_shape --preset full --skeleton quadruped --out checkpoints/shape_quadruped_stylized.pt "
    "--max-minutes 45 --threads 1",
    "python -m zptlib.train.train_pose --preset full --skeleton quadruped --steps 6500 --max-minutes 55 --threads 1",
    "python -m zptlib.train.train_pose --preset full --skeleton quadruped --pose-characters quadrupeds-all "
    "--shape-checkpoint checkpoints/shape_quadruped_stylized.pt --steps 6500 --max-minutes 55 --transforms joints "
    "--weight-supervision 0.1 --residual-penalty 1.0 --threads 1 --out checkpoints/pose_transforms_quadruped.pt",
    "python -m zptlib.train.train_joints --preset full --from checkpoints/pose_transforms_quadruped.pt --weight-steps 1500 "
    "--regressor-sets --ridge 1e-2 --out checkpoints/pose_kinematic_quadruped.pt",
    "python -m zptlib.train.train_pose --preset full --skeleton quadruped --steps 4000 --part-source labels --no-residual "
    "--transforms parts --out checkpoints/part_level_quadruped_stylized.pt --max-minutes 25 --threads 1",
)


@functools.lru_cache(maxsize=1)
def average_quadruped():
    """The average quadruped, a rigged :class:`~zptlib.core.character.Character` on ``QUADRUPED`` (read once)."""
    from zptlib.core.character import Character

    if not AVATAR_FILE.exists():
        raise FileNotFoundError(f"the average quadruped is missing: {AVATAR_FILE} (it is committed)")
    return Character.load(AVATAR_FILE)


@dataclass
class QuadrupedPoses:
    """Quadruped poses with where they come from.

    Attributes
    ----------
    poses : (P, 24, 3) float32 axis-angle local rotations on ``QUADRUPED`` (zero root translation).
    source : (P,) str the clip of each pose, or ``"sampled"``.
    frame : (P,) int64 its frame in that clip (-1 for sampled poses).
    """

    poses: np.ndarray = field(repr=False)
    source: np.ndarray = field(repr=False)
    frame: np.ndarray = field(repr=False)

    def __len__(self) -> int:
        return len(self.poses)

    def subset(self, index) -> QuadrupedPoses:
        """The poses at ``index`` (an int array)."""
        idx = np.asarray(index, dtype=np.int64)
        return QuadrupedPoses(self.poses[idx], self.source[idx], self.frame[idx])

    def labels(self) -> list[str]:
        """``"walk 12"`` per pose (``"sampled 3"`` counts the sampled ones)."""
        out, k = [], 0
        for s, f in zip(self.source, self.frame):
            if s == "sampled":
                out.append(f"sampled {k}")
                k += 1
            else:
                out.append(f"{s} {int(f)}")
        return out


@functools.lru_cache(maxsize=4)
def read_test_poses(path: Path, noun: str = "quadruped") -> QuadrupedPoses:
    """The committed test poses of an animal (``poses``, ``source``, ``frame`` of an ``.npz``), read once
    per file; :func:`quadruped_test_poses` and :func:`clip_poses` hand out copies."""
    if not path.exists():
        raise FileNotFoundError(f"the {noun} test poses are missing: {path} (they are committed)")
    with np.load(path) as z:
        return QuadrupedPoses(
            z["poses"].astype(np.float32), z["source"].astype(str), z["frame"].astype(np.int64)
        )


def quadruped_test_poses() -> QuadrupedPoses:
    """The 500 quadruped test poses (see the module docstring); a fresh copy each call."""
    t = read_test_poses(TEST_POSES_FILE)
    return QuadrupedPoses(t.poses.copy(), t.source.copy(), t.frame.copy())


def clip_poses(name: str) -> np.ndarray:
    """Every frame of one named hippo test clip, ``(T, 24, 3) float32`` (zero root translation)."""
    return clip_frames(read_test_poses(TEST_POSES_FILE), name, CLIPS, "quadruped")


def clip_frames(t: QuadrupedPoses, name: str, clips: tuple[str, ...], noun: str) -> np.ndarray:
    """Every frame of the clip ``name`` among test poses ``t``, in frame order, ``(T, 24, 3) float32``
    (a copy); an unknown name is an error listing ``clips``."""
    if name not in clips:
        raise ValueError(f"unknown {noun} clip {name!r}; the clips are {clips}")
    keep = t.source == name
    return t.poses[keep][np.argsort(t.frame[keep])].copy()


def tail_mask(character) -> np.ndarray:
    """(V,) bool the vertices of a rigged animal whose summed tail weight is at least 0.5."""
    skel = character.skeleton
    tail = skel.joint_to_part == skel.part_index("tail")
    return np.asarray(character.weights, dtype=np.float64)[:, tail].sum(1) >= 0.5


def body_length(character) -> float:
    """Body length of a rigged animal (metres): the z extent of its rest vertices, tail excluded
    (:func:`tail_mask`), the length the quadruped frame sets to 1 m."""
    v = np.asarray(character.vertices, dtype=np.float64)
    body = ~tail_mask(character)
    return float(np.ptp(v[body, 2] if body.any() else v[:, 2]))


def pose_checkpoint(path: str | Path | None = None) -> Path:
    """The quadruped pose checkpoint: ``path``, else ``$ZPT_QUADRUPED_POSE_CHECKPOINT``, else
    ``checkpoints/pose_kinematic_quadruped.pt``.

    Raises
    ------
    FileNotFoundError
        The checkpoint or the shape module its config names is missing; the message gives the
        training commands (:data:`TRAIN_COMMANDS`).
    """
    p = Path(path or os.environ.get(CHECKPOINT_ENV) or REPO_ROOT / "checkpoints" / POSE_CHECKPOINT)
    return checked_pose_checkpoint(p, "quadruped", TRAIN_COMMANDS, "docs/quadrupeds.md")


def checked_pose_checkpoint(p: Path, skeleton: str, commands: tuple[str, ...], doc: str) -> Path:
    """``p`` once it is there, a pose module on ``skeleton``, and the shape module its config names is
    there too (an animal's :func:`pose_checkpoint`); the errors name the training ``commands`` and ``doc``."""
    import torch

    how = "; ".join(f"`{c}`" for c in commands)
    if not p.exists():
        raise FileNotFoundError(
            f"the {skeleton} pose checkpoint is missing: {p}; train it with {how} ({doc})"
        )
    ck = torch.load(p, map_location="cpu", weights_only=False)
    skel = ck.get("config", {}).get("model", {}).get("skeleton", "human")
    if skel != skeleton:
        raise ValueError(f"{p} is a pose module on the {skel!r} skeleton, not a {skeleton} one")
    shape = (REPO_ROOT / ck["config"]["shape_checkpoint"]).resolve()
    if not shape.exists():
        raise FileNotFoundError(
            f"the {skeleton} shape checkpoint {shape} that {p.name} reads is missing; train it with {how}"
        )
    return p
