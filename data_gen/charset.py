"""Writing a set of characters with their training samples (one layout for all sets; the layout
and its reader are :mod:`zptlib.io.datasets`).

``surface_part`` / ``occ_part`` come from each character's own rig (argmax skinning weight through
the parts table; ``occ_part`` is the part of the nearest vertex): training uses them only for
humans, evaluation uses them as ground truth on the test sets.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from zptlib.core.character import Character
from zptlib.io.datasets import SAMPLE_KEYS
from zptlib.core.sampling import occupancy, sample_occupancy_queries, sample_surface


def character_samples(
    character: Character, n_surface: int, n_occupancy: int, seed: int
) -> dict[str, np.ndarray]:
    """Surface samples and labelled occupancy queries of one character (keys: :data:`SAMPLE_KEYS`)."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    labels = character.part_labels()
    v, f = character.vertices, character.faces
    surf = sample_surface(v, f, n_surface, seed=int(rng.integers(2**31)))
    q = sample_occupancy_queries(v, f, n_occupancy, seed=int(rng.integers(2**31)))
    return {
        "surface_face": surf.face.astype(np.int32),
        "surface_bary": surf.bary,
        "surface_part": surf.labels(labels, f).astype(np.int8),
        "occ_points": q,
        "occ_inside": occupancy(v, f, q),
        "occ_part": labels[cKDTree(v).query(q)[1]].astype(np.int8),
    }


def _character_files(character: Character, path: Path, n_surface: int, n_occupancy: int, seed: int) -> dict:
    """One item of :func:`save_character_set`: write the character, return its samples."""
    character.save(path)
    return character_samples(character, n_surface, n_occupancy, seed)


def save_character_set(out_dir: Path, characters: list[Character], n_surface: int, n_occupancy: int,
                       seed: int, desc: str = "characters", workers: int = 1) -> None:  # fmt: skip
    """Write ``characters/*.npz`` and ``samples.npz`` for a list of characters.

    Character ``i`` takes the ``i``-th sample seed drawn from ``seed``; the seeds are drawn here,
    before the characters are handed to ``workers`` processes, so the files do not depend on it.
    """
    from zptlib.core.parallel import starmap

    out_dir = Path(out_dir)
    (out_dir / "characters").mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    seeds = [int(rng.integers(2**31)) for _ in characters]
    args = [(c, out_dir / "characters" / f"{c.name}.npz", n_surface, n_occupancy, s)
            for c, s in zip(characters, seeds)]  # fmt: skip
    samples = starmap(_character_files, args, workers=workers, desc=desc)
    np.savez_compressed(out_dir / "samples.npz", names=np.array([c.name for c in characters]),
                        **{k: np.stack([s[k] for s in samples]) for k in SAMPLE_KEYS})  # fmt: skip
