"""Training humans: Anny phenotypes drawn at random (the paper's 40 SMPL humans).

Phenotype ranges (Anny's parameters are in [0, 1]; documented here, used by ``sample_humans``):

============  ============  ================================================================
phenotype     range         why
============  ============  ================================================================
gender        [0, 1]        full range, male (0) to female (1)
age           [0.6, 1.0]    adults only: Anny's age anchors are newborn -1/3, baby 0, child 1/3,
                            young 2/3 (about 25 years), old 1; 0.6 is a late-teen / young adult
muscle        [0.1, 0.9]    clear of the extremes, whose blendshapes exaggerate the surface
weight        [0.1, 0.9]    idem
height        [0.15, 0.55]  adult statures, about 1.45 m to 1.9 m (Anny's height 0.5 at age 2/3
                            is already 1.84 m, 1.0 is 2.4 m)
proportions   [0.2, 0.8]    idem
============  ============  ================================================================
"""

from __future__ import annotations

import numpy as np

from zptlib.core.body import anny_characters
from zptlib.core.character import Character

#: Documented phenotype ranges of the training humans (low, high).
PHENOTYPE_RANGES: dict[str, tuple[float, float]] = {
    "gender": (0.0, 1.0),
    "age": (0.6, 1.0),
    "muscle": (0.1, 0.9),
    "weight": (0.1, 0.9),
    "height": (0.15, 0.55),
    "proportions": (0.2, 0.8),
}


def sample_phenotypes(n: int, seed: int) -> dict[str, np.ndarray]:
    """Uniform phenotypes inside :data:`PHENOTYPE_RANGES`: name -> (n,) float64."""
    rng = np.random.default_rng(seed)
    return {k: rng.uniform(lo, hi, size=n) for k, (lo, hi) in PHENOTYPE_RANGES.items()}


def sample_humans(n: int, seed: int) -> list[Character]:
    """Draw ``n`` Anny humans in T-pose, canonical frame.

    Parameters
    ----------
    n : number of humans.
    seed : random seed; same seed, same humans.

    Returns
    -------
    list of Characters with rest mesh, faces, 21-joint skinning weights and rest joints;
    ``meta["phenotype"]`` holds the drawn values.
    """
    if n <= 0:
        raise ValueError(f"n must be positive, got {n}")
    ph = sample_phenotypes(n, seed)
    chars = anny_characters(ph, names=[f"human-{seed}-{i:03d}" for i in range(n)])
    for c in chars:
        c.meta["seed"] = seed
    return chars


def _pose_seed(seed: int, i: int) -> int:
    """Seed of human ``i``'s training poses (one stream per human, apart from the sample stream)."""
    return seed * 100003 + 7919 * (i + 1)


def build_human_set(out_dir, preset: str, seed: int, workers: int = 1) -> dict:
    """Write the training humans of a preset (``python -m data_gen.build humans``).

    Files: the character-set layout of :mod:`zptlib.io.datasets` (``characters/*.npz``, ``samples.npz``) plus
    ``poses.npz`` with ``poses (H, P, J, 3)`` axis-angle training poses. Posed meshes are not
    stored: a loader poses a rest mesh by LBS on the fly (well under a millisecond per pose),
    which keeps the full set at tens of MB instead of the ~330 GB that 200,000 posed meshes of
    13,718 float32 vertices and their samples would take.

    The Anny bodies are built here (a few milliseconds each); each human's samples and poses,
    seeded by its index, are computed by ``workers`` processes.
    """
    from pathlib import Path

    from data_gen.charset import save_character_set
    from zptlib.core.parallel import starmap
    from zptlib.core.pose import sample_poses
    from zptlib.core.presets import data_preset

    cfg = data_preset(preset)
    out_dir = Path(out_dir)
    humans = sample_humans(cfg.n_humans, seed)
    save_character_set(
        out_dir, humans, cfg.n_surface, cfg.n_occupancy, seed + 1, desc="humans", workers=workers
    )
    args = [(cfg.poses_per_human, _pose_seed(seed, i)) for i in range(len(humans))]
    poses = starmap(sample_poses, args, workers=workers, desc="human poses")
    np.savez_compressed(out_dir / "poses.npz", poses=np.stack(poses))
    return {
        "humans": len(humans),
        "poses_per_human": cfg.poses_per_human,
        "pairs": len(humans) * cfg.poses_per_human,
        "surface_samples": cfg.n_surface,
        "occupancy_points": cfg.n_occupancy,
        "vertices": int(humans[0].num_vertices),
        "faces": int(len(humans[0].faces)),
    }
