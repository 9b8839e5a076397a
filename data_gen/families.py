"""Every style family of stylized characters in one registry, and mixed sets drawn from them.

The characters people want to pose are game and cartoon characters, not humans with a bigger head.
Each family is a documented generator of rigged characters with exact skinning (so LBS ground truth
and part labels stay exact), with its own train / test parameter tables:

==========  ======================================================  ==============================
family      what                                                    generator
==========  ======================================================  ==============================
classic     Anny humans with extrapolated proportions, accessories  :mod:`data_gen.stylize`
            and re-meshing (the kit's first stylized family)
chibi       super-deformed: head 27-43 % of the height, stubby      :mod:`data_gen.cartoon`
            limbs, big hands and feet
cartoon     lanky or heavy bodies, oversized hands and feet         :mod:`data_gen.cartoon`
lowpoly     a human, chibi or cartoon body decimated to 300-2,000   :mod:`data_gen.cartoon`
            faces, flat shading
robot       hard-surface robots and mechs: rigid per-bone           :mod:`data_gen.hardsurface`
            primitives, one-hot skinning, armour plates
mannequin   blocky mannequins: segmented limbs, ball joints,        :mod:`data_gen.hardsurface`
            paddle hands (**test-only family**)
costume     Anny humans with long hair, skirts, capes and loose     :mod:`data_gen.costume`
            sleeves skinned to the head, pelvis, spine or arms
==========  ======================================================  ==============================

The test-only family (:data:`TEST_ONLY_FAMILY`) never appears in a training mix, so a test set
still measures generalisation to a kind of character the shape module has not seen; the other
families also hold test-only variants of their own (see each generator's docstring). A mix spreads
``n`` characters over the families as evenly as it can (:func:`family_counts`); family ``k`` of the
registry draws its characters with the seed ``seed * 100 + k``, so adding a family at the end of the
registry leaves the others' characters unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from zptlib.core.character import Character

#: ``val`` draws from the training families with their training parameter tables (another seed): the
#: set on which post-processing and other choices are made, so that no choice is tuned on a test set.
SPLITS = ("train", "val", "test")


@dataclass(frozen=True)
class Family:
    """One registered style family.

    Attributes
    ----------
    name : family name (stored in each character's ``meta["style_family"]``).
    description : one line on what it makes.
    sample : ``(n, seed, split) -> list[Character]``, per-item seeded.
    """

    name: str
    description: str
    sample: Callable[[int, int, str], list[Character]]


def _classic(n: int, seed: int, split: str) -> list[Character]:
    from data_gen.stylize import sample_stylized

    return sample_stylized(split, n, seed, progress=False)


def _cartoon(kind: str) -> Callable[[int, int, str], list[Character]]:
    def sample(n: int, seed: int, split: str) -> list[Character]:
        from data_gen.cartoon import sample_family

        return sample_family(kind, n, seed, split)

    return sample


def _costume(n: int, seed: int, split: str) -> list[Character]:
    from data_gen.costume import sample_costume

    return sample_costume(n, seed, split)


def _hardsurface(kind: str) -> Callable[[int, int, str], list[Character]]:
    def sample(n: int, seed: int, split: str) -> list[Character]:
        from data_gen.hardsurface import sample_hardsurface

        return sample_hardsurface(kind, n, seed, split)

    return sample


#: The registry, in a fixed order (a family's index seeds it, see the module docstring).
FAMILIES: dict[str, Family] = {
    f.name: f
    for f in (
        Family("classic", "Anny humans, extrapolated proportions, accessories, re-meshed", _classic),
        Family("chibi", "super-deformed: big head, stubby limbs", _cartoon("chibi")),
        Family("cartoon", "lanky or heavy cartoon bodies, oversized hands and feet", _cartoon("cartoon")),
        Family("lowpoly", "bodies decimated to 300-2,000 faces", _cartoon("lowpoly")),
        Family("robot", "hard-surface robots and mechs, rigid pieces", _hardsurface("robot")),
        Family("mannequin", "blocky mannequins with ball joints", _hardsurface("mannequin")),
        Family("costume", "humans with long hair, skirts, capes, loose sleeves", _costume),
    )
}
#: The family kept out of every training mix.
TEST_ONLY_FAMILY = "mannequin"


def families_of(split: str) -> tuple[str, ...]:
    """The families a split draws from (training and validation leave :data:`TEST_ONLY_FAMILY` out)."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    return tuple(f for f in FAMILIES if split == "test" or f != TEST_ONLY_FAMILY)


def family_counts(n: int, split: str) -> dict[str, int]:
    """How many of ``n`` characters each family of a split gets: as even as possible, the
    remainder to the first families of the registry."""
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    names = families_of(split)
    base, extra = divmod(n, len(names))
    return {f: base + (i < extra) for i, f in enumerate(names)}


def sample_family(name: str, n: int, seed: int, split: str = "train") -> list[Character]:
    """``n`` characters of one family, tagged with ``meta["style_family"]``."""
    if name not in FAMILIES:
        raise ValueError(f"unknown style family {name!r}; families are {tuple(FAMILIES)}")
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    if split != "test" and name == TEST_ONLY_FAMILY:
        raise ValueError(f"{name!r} is the test-only family: it has no {split} characters")
    # Validation characters come from the training parameter tables (only the seed differs).
    chars = FAMILIES[name].sample(n, seed, "test" if split == "test" else "train") if n else []
    for c in chars:
        c.meta["style_family"] = name
    return chars


def sample_mix(n: int, seed: int, split: str = "train") -> list[Character]:
    """``n`` characters spread over the split's families (:func:`family_counts`), family by family
    in registry order; family ``k`` uses the seed ``seed * 100 + k``."""
    out: list[Character] = []
    index = {f: k for k, f in enumerate(FAMILIES)}
    for name, count in family_counts(n, split).items():
        out += sample_family(name, count, seed * 100 + index[name], split)
    return out


def build_families_set(out_dir, preset: str, seed: int, split: str, workers: int = 1) -> dict:
    """Builder of the ``stylized-train`` / ``stylized-val`` / ``stylized-test`` sets: a mix of the
    split's families (:func:`sample_mix`), written with samples in the character-set layout of
    :mod:`zptlib.io.datasets`; the counts record the characters per family and their measured head
    share and face count ranges (:mod:`data_gen.measure`).

    ``stylized-val`` holds as many characters per family as ``stylized-test`` (the test-only
    family left out), drawn with the training parameter tables."""
    from pathlib import Path

    from data_gen.charset import save_character_set
    from data_gen.measure import measure
    from zptlib.core.presets import data_preset

    cfg = data_preset(preset)
    if split == "train":
        n = cfg.n_stylized_train
    elif split == "test":
        n = cfg.n_stylized_test
    else:
        n = cfg.n_stylized_test - family_counts(cfg.n_stylized_test, "test")[TEST_ONLY_FAMILY]
    chars = sample_mix(n, seed, split)
    for i, c in enumerate(chars):
        # One naming scheme for the whole set (the generators name their characters their own way).
        c.meta["generator_name"] = c.name
        c.name = f"stylized-{split}-{seed}-{i:04d}-{c.meta['style_family']}"
    save_character_set(Path(out_dir), chars, cfg.n_surface, cfg.n_occupancy, seed + 1,
                       desc=f"stylized-{split}", workers=workers)  # fmt: skip
    per: dict[str, dict] = {}
    for c in chars:
        m = measure(c)
        d = per.setdefault(c.meta["style_family"], {"characters": 0, "head_share": [], "faces": []})
        d["characters"] += 1
        d["head_share"].append(m.head_share)
        d["faces"].append(m.num_faces)
    counts = {"characters": n, "families": len(per), "surface_samples": cfg.n_surface,
              "occupancy_points": cfg.n_occupancy}  # fmt: skip
    counts["per_family"] = {
        f: {"characters": d["characters"], "head_share": [round(min(d["head_share"]), 3), round(max(d["head_share"]), 3)],
            "faces": [int(min(d["faces"])), int(max(d["faces"]))]}
        for f, d in per.items()
    }  # fmt: skip
    return counts
