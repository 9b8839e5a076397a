"""Build the kit's datasets into ``data/<preset>/<set>/``, each with a ``manifest.json``.

Usage::

    python -m data_gen.build humans --preset fast
    python -m data_gen.build all --preset full --workers 2

A second run with the same arguments and unchanged generator code is a cache hit and returns in
seconds: the manifest records the preset, seed, sizes and a hash of the generating source code;
when all match and the listed files exist, nothing is rebuilt. ``--force`` rebuilds.

Each set registers a builder ``fn(out_dir, preset_name, seed, workers) -> dict`` in :data:`SETS`;
the builder writes its files into ``out_dir`` and returns the counts to store in the manifest.

``--workers N`` computes the items of a set (humans, stylized and clothed characters, their
samples, the posed evaluation characters) in N processes (:mod:`zptlib.core.parallel`). Every item's
seeds and parameters are drawn in the main process from the set's seed and the item's index, as
with one worker, and the results are collected in index order: a set is the same for every N,
and N is recorded in the manifest only next to the build time, outside its cache key and hash.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.metadata
import json
import platform
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from zptlib import REPO_ROOT
from zptlib.core import parallel
from zptlib.io.datasets import set_dir
from zptlib.core.presets import PRESETS, as_dict, data_preset, preset_name

#: Base seed of each set; far apart so that no two sets share a random stream.
SET_SEEDS = {
    "humans": 0,
    "motions": 500,
    # The stylized sets are drawn from the style families (data_gen/families.py); the seeds are
    # those the families sets were first built with, so their characters did not change.
    "stylized-train": 5000,
    "stylized-test": 6000,
    "stylized-val": 7000,
    "clothed-test": 3000,
    # Clothed humans for the joint regressor of the kinematic pose module only (zptlib.train.train_joints).
    "clothed-train": 4100,
    "eval-pairs": 4000,
    # Quadrupeds (issue (H)): the seed also draws the animals (``make_quadruped(kind, seed * 100_000 + i)``).
    "quadrupeds": 8000,
    "quadruped-val": 8100,
    "hippo-test": 8200,
    # Stylized quadrupeds: item i is make_stylized_quadruped(seed * 100_000 + i, "train").
    "quadruped-stylized": 8300,
    # Its test split: item i is make_stylized_quadruped(seed * 100_000 + i, "test").
    "quadruped-stylized-test": 8400,
    # Two-legged creatures (issue (W)): item i of a family is make_creature(family, seed * 100_000 + i, split).
    "creatures": 8500,
    "creature-val": 8600,
    "creature-test": 8700,
    # Real rigged characters (issue (K); data_gen/real.py): choices on real-val, tables on real-test.
    "real-val": 9000,
    "real-test": 9100,
    # A third pool of real characters (sources.json records with "split": "train") for building and
    # choosing; the seed draws the training motions of its clip-less humanoids.
    "real-train": 9200,
}

# Source files whose content defines every set; editing one invalidates every cached set.
_CORE_SOURCES = ("zptlib/core/skeleton.py", "zptlib/core/sampling.py", "zptlib/core/pose.py", "zptlib/core/frame.py",
                 "zptlib/core/character.py", "zptlib/core/lbs.py", "zptlib/core/presets.py", "zptlib/core/mesh.py",
                 "zptlib/core/body.py", "data_gen/charset.py")  # fmt: skip


@dataclass(frozen=True)
class SetSpec:
    """A registered dataset: its builder, the sets it reads and its own source files.

    The cache key hashes the core sources plus ``sources``, so editing one generator does not
    invalidate (and force a rebuild of) the sets of the others.
    """

    build: Callable[[Path, str, int, int], dict]
    needs: tuple[str, ...] = ()
    sources: tuple[str, ...] = ()


# Each builder imports its generator only when run, so ``--help`` and a cache hit stay fast.
def _build_humans(out_dir: Path, preset: str, seed: int, workers: int) -> dict:
    from data_gen.humans import build_human_set

    return build_human_set(out_dir, preset, seed, workers)


def _build_motions(out_dir: Path, preset: str, seed: int, workers: int) -> dict:
    # One file of procedural clips in about a second: not worth the workers.
    from data_gen.motion_set import build_motion_set

    return build_motion_set(out_dir, preset, seed)


def _build_stylized(split: str) -> Callable[[Path, str, int, int], dict]:
    def build_split(out_dir: Path, preset: str, seed: int, workers: int) -> dict:
        from data_gen.families import build_families_set

        return build_families_set(out_dir, preset, seed, split, workers)

    return build_split


def _build_clothed_test(out_dir: Path, preset: str, seed: int, workers: int) -> dict:
    from data_gen.clothing import build_clothed_test

    return build_clothed_test(out_dir, preset, seed, workers)


def _build_clothed_train(out_dir: Path, preset: str, seed: int, workers: int) -> dict:
    from data_gen.clothing import CLOTHED_TRAIN_CHARACTERS, build_clothed_test

    return build_clothed_test(out_dir, preset, seed, workers, n=CLOTHED_TRAIN_CHARACTERS[preset])


def _build_real(split: str) -> Callable[[Path, str, int, int], dict]:
    def build_split(out_dir: Path, preset: str, seed: int, workers: int) -> dict:
        from data_gen.real import build_real_set

        return build_real_set(out_dir, preset, seed, split)

    return build_split


_REAL = ("data_gen/real.py", "data_gen/real_assets/sources.json", "zptlib/io/gltf_rig.py", "zptlib/io/rig_parts.py",
         "zptlib/io/rig_motion.py", "zptlib/io/gltf_compression.py", "data_gen/motions.py", "data_gen/val_motions.py",
         "data_gen/clips.py")  # fmt: skip
_REAL_TRAIN = _REAL + ("data_gen/train_motions.py",)


def _build_eval_pairs(out_dir: Path, preset: str, seed: int, workers: int) -> dict:
    from data_gen.eval_pairs import build_eval_pairs

    return build_eval_pairs(out_dir, preset, seed, workers)


def quadruped_family_counts(n: int, weights: dict[str, int]) -> dict[str, int]:
    """``n`` animals spread over the families in proportion to ``weights`` (largest remainder, ties
    to the earlier family): ``TRAINING_COUNTS`` itself for n = 34, two of each for n = 8."""
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    total = sum(weights.values())
    exact = {f: n * w / total for f, w in weights.items()}
    out = {f: int(x) for f, x in exact.items()}
    order = sorted(weights, key=lambda f: (-(exact[f] - out[f]), list(weights).index(f)))
    for f in order[: n - sum(out.values())]:
        out[f] += 1
    return out


def quadruped_set_characters(
    name: str, preset: str, seed: int, workers: int = 1, n: int | None = None
) -> list:
    """The animals of a quadruped set (``quadrupeds``, ``quadruped-val``, ``hippo-test``,
    ``quadruped-stylized``), renamed
    ``<set>-<i>-<family>`` (the generator's name kept in ``meta["generator_name"]``).

    ``quadrupeds``: the first animals of each family of ``training_shapes(seed)`` (split ``train``;
    the full preset's 34 are all of them, the fast preset's a subset); ``quadruped-val``: as many
    per family from ``sample_quadrupeds(family, k, seed, "train")`` with the set's own seed, so
    never a training animal; ``hippo-test``: ``sample_hippos(n, seed)``; ``quadruped-stylized``:
    ``sample_stylized_quadrupeds(n, seed, "train")`` (``data_gen.quadruped_styles``: train-split
    accessories only, the test-only kinds stay out); ``quadruped-stylized-test``: the same generator's
    ``"test"`` split with the set's own seed (wings and antlers possible, never trained on). ``n``
    overrides the preset's count (tests)."""
    from data_gen import quadrupeds as quads

    cfg = data_preset(preset)
    if name in ("quadruped-stylized", "quadruped-stylized-test"):
        from data_gen import quadruped_styles as styles

        test = name.endswith("-test")
        k = (cfg.n_quadruped_stylized_test if test else cfg.n_quadruped_stylized) if n is None else n
        # Item i is make_stylized_quadruped(seed * 100_000 + i): sample_stylized_quadrupeds' numbering.
        args = [(seed * 100_000 + i, "test" if test else "train") for i in range(k)]
        chars = parallel.starmap(
            styles.make_stylized_quadruped, args, workers=workers, desc=f"{name} animals"
        )
        for i, c in enumerate(chars):
            c.meta["generator_name"] = c.name
            c.name = f"{name}-{i:04d}-{c.meta['family']}"
        return chars
    if name == "quadrupeds":
        counts = quadruped_family_counts(cfg.n_quadrupeds if n is None else n, quads.TRAINING_COUNTS)
        kinds = [(f, k, "train") for f, k in counts.items()]
    elif name == "quadruped-val":
        counts = quadruped_family_counts(
            cfg.n_quadruped_val if n is None else n, dict.fromkeys(quads.FAMILIES, 1)
        )
        kinds = [(f, k, "train") for f, k in counts.items()]
    elif name == "hippo-test":
        kinds = [("hippo", cfg.n_hippo_test if n is None else n, "test")]
    else:
        raise ValueError(f"{name!r} is not a quadruped set")
    # Item i of a family is make_quadruped(kind, seed * 100_000 + i, split): sample_quadrupeds' and
    # sample_hippos' numbering, drawn here so that workers build them in any order.
    args = [(kind, seed * 100_000 + i, split) for kind, k, split in kinds for i in range(k)]
    chars = parallel.starmap(quads.make_quadruped, args, workers=workers, desc=f"{name} animals")
    for i, c in enumerate(chars):
        c.meta["generator_name"] = c.name
        c.name = f"{name}-{i:04d}-{c.meta['family']}"
    return chars


def build_quadruped_set(out_dir: Path, preset: str, seed: int, name: str, workers: int = 1,
                        n: int | None = None) -> dict:  # fmt: skip
    """Builder of the quadruped sets: :func:`quadruped_set_characters` written with surface and
    occupancy samples in the character-set layout (``data_gen.charset``, like ``stylized-train``);
    the counts record the animals per family and their measured ranges (``quadrupeds.measure``),
    and for ``quadruped-stylized`` the characters per accessory kind and per look."""
    from data_gen.charset import save_character_set

    cfg = data_preset(preset)
    chars = quadruped_set_characters(name, preset, seed, workers, n)
    save_character_set(Path(out_dir), chars, cfg.n_surface, cfg.n_occupancy, seed + 1, desc=name,
                       workers=workers)  # fmt: skip
    per: dict[str, dict] = {}
    for c in chars:
        m = c.meta["measurements"]
        d = per.setdefault(
            c.meta["family"], {"characters": 0, "length_height": [], "leg_ratio": [], "faces": []}
        )
        d["characters"] += 1
        for k in ("length_height", "leg_ratio"):
            d[k].append(m[k])
        d["faces"].append(m["num_faces"])
    counts = {"characters": len(chars), "skeleton": "quadruped", "surface_samples": cfg.n_surface,
              "occupancy_points": cfg.n_occupancy}  # fmt: skip
    counts["per_family"] = {
        f: {"characters": d["characters"], "faces": [int(min(d["faces"])), int(max(d["faces"]))],
            **{k: [round(min(d[k]), 3), round(max(d[k]), 3)] for k in ("length_height", "leg_ratio")}}
        for f, d in per.items()
    }  # fmt: skip
    if name in ("quadruped-stylized", "quadruped-stylized-test"):
        from data_gen import quadruped_styles as styles

        kinds = [k for c in chars for k in c.meta["accessory_kinds"]]
        looks = [k for c in chars for k in c.meta["looks"]]
        counts["per_accessory"] = {k: kinds.count(k) for k in styles.ACCESSORY_KINDS}
        counts["per_look"] = {k: looks.count(k) for k in styles.LOOKS}
        counts["components"] = [min(c.meta["measurements"]["num_components"] for c in chars),
                                max(c.meta["measurements"]["num_components"] for c in chars)]  # fmt: skip
    return counts


def creature_set_characters(
    name: str, preset: str, seed: int, workers: int = 1, n: int | None = None
) -> list:
    """The creatures of a creature set, spread evenly over ``data_gen.creatures.FAMILIES`` (largest
    remainder), renamed ``<set>-<i>-<family>``: ``creatures`` and ``creature-val`` from the training
    ranges (each with its own seed, so never the same creature), ``creature-test`` from the widened
    test ranges. ``n`` overrides the preset's count (tests)."""
    from data_gen import creatures as cr

    cfg = data_preset(preset)
    k = {
        "creatures": cfg.n_creatures,
        "creature-val": cfg.n_creature_val,
        "creature-test": cfg.n_creature_test,
    }
    if name not in k:
        raise ValueError(f"{name!r} is not a creature set")
    split = "test" if name == "creature-test" else "train"
    counts = quadruped_family_counts(k[name] if n is None else n, dict.fromkeys(cr.FAMILIES, 1))
    args = [(fam, seed * 100_000 + i, split) for fam, c in counts.items() for i in range(c)]
    chars = parallel.starmap(cr.make_creature, args, workers=workers, desc=f"{name} creatures")
    for i, c in enumerate(chars):
        c.meta["generator_name"] = c.name
        c.name = f"{name}-{i:04d}-{c.meta['family']}"
    return chars


def build_creature_set(out_dir: Path, preset: str, seed: int, name: str, workers: int = 1,
                       n: int | None = None) -> dict:  # fmt: skip
    """Builder of the creature sets: :func:`creature_set_characters` written with surface and
    occupancy samples in the character-set layout; the counts record the creatures per family and
    their measured hip heights and faces."""
    from data_gen.charset import save_character_set

    cfg = data_preset(preset)
    chars = creature_set_characters(name, preset, seed, workers, n)
    save_character_set(Path(out_dir), chars, cfg.n_surface, cfg.n_occupancy, seed + 1, desc=name,
                       workers=workers)  # fmt: skip
    per: dict[str, dict] = {}
    for c in chars:
        m = c.meta["measurements"]
        d = per.setdefault(c.meta["family"], {"characters": 0, "hip_height": [], "faces": []})
        d["characters"] += 1
        d["hip_height"].append(m["hip_height"])
        d["faces"].append(m["num_faces"])
    return {
        "characters": len(chars), "skeleton": "creature", "surface_samples": cfg.n_surface,
        "occupancy_points": cfg.n_occupancy,
        "per_family": {f: {"characters": d["characters"], "faces": [int(min(d["faces"])), int(max(d["faces"]))],
                           "hip_height": [round(min(d["hip_height"]), 3), round(max(d["hip_height"]), 3)]}
                       for f, d in per.items()},
    }  # fmt: skip


def _build_creatures(name: str) -> Callable[[Path, str, int, int], dict]:
    def build_set(out_dir: Path, preset: str, seed: int, workers: int) -> dict:
        return build_creature_set(out_dir, preset, seed, name, workers)

    return build_set


def _build_quadrupeds(name: str) -> Callable[[Path, str, int, int], dict]:
    def build_set(out_dir: Path, preset: str, seed: int, workers: int) -> dict:
        return build_quadruped_set(out_dir, preset, seed, name, workers)

    return build_set


_STYLIZE = ("data_gen/stylize.py", "data_gen/accessories.py", "data_gen/remesh.py")
_FAMILIES = _STYLIZE + ("data_gen/families.py", "data_gen/cartoon.py", "data_gen/hardsurface.py",
                        "data_gen/costume.py", "data_gen/measure.py", "data_gen/clothing.py", "data_gen/humans.py")  # fmt: skip
_QUADRUPEDS = ("data_gen/quadrupeds.py", "data_gen/remesh.py", "data_gen/build.py")
_CREATURES = ("data_gen/creatures.py", "data_gen/quadrupeds.py", "data_gen/remesh.py", "data_gen/build.py")
_QUADRUPED_STYLES = _QUADRUPEDS + ("data_gen/quadruped_styles.py", "data_gen/accessories.py")
_MOTIONS = ("data_gen/motion_set.py", "data_gen/motions.py", "data_gen/clips.py", "data_gen/train_motions.py")

#: Every set, in build order for ``all``; ``sources`` are the files (besides the core ones) whose
#: content defines the set.
SETS: dict[str, SetSpec] = {
    "humans": SetSpec(_build_humans, sources=("data_gen/humans.py",)),
    "motions": SetSpec(_build_motions, sources=_MOTIONS),
    # Spread over the style families; choices (post-processing, recipes) are made on
    # stylized-val, never on stylized-test.
    "stylized-train": SetSpec(_build_stylized("train"), sources=_FAMILIES),
    "stylized-test": SetSpec(_build_stylized("test"), sources=_FAMILIES),
    "stylized-val": SetSpec(_build_stylized("val"), sources=_FAMILIES),
    "clothed-test": SetSpec(_build_clothed_test, sources=("data_gen/clothing.py", "data_gen/humans.py")),
    "clothed-train": SetSpec(_build_clothed_train, sources=("data_gen/clothing.py", "data_gen/humans.py")),
    "eval-pairs": SetSpec(
        _build_eval_pairs,
        needs=("motions", "stylized-test", "clothed-test"),
        sources=("data_gen/eval_pairs.py", "zptlib/io/datasets.py", "data_gen/humans.py"),
    ),
    # Quadrupeds (issue (H)): rigged procedural animals on the QUADRUPED skeleton. Settings are
    # chosen on quadruped-val; hippo-test is test-only (no hippo in any training set).
    "quadrupeds": SetSpec(_build_quadrupeds("quadrupeds"), sources=_QUADRUPEDS),
    "quadruped-val": SetSpec(_build_quadrupeds("quadruped-val"), sources=_QUADRUPEDS),
    "hippo-test": SetSpec(_build_quadrupeds("hippo-test"), sources=_QUADRUPEDS),
    # Rest-pose stylized quadrupeds (exaggerated training-family animals with accessories) for the
    # quadruped shape module; the test-only accessory kinds are in no set yet.
    "quadruped-stylized": SetSpec(_build_quadrupeds("quadruped-stylized"), sources=_QUADRUPED_STYLES),
    # Their test split (test-only: wings and antlers possible), for the shape module's parts.
    "quadruped-stylized-test": SetSpec(
        _build_quadrupeds("quadruped-stylized-test"), sources=_QUADRUPED_STYLES
    ),
    # Two-legged creatures with tails (issue (W)): training, validation and test-range creatures.
    "creatures": SetSpec(_build_creatures("creatures"), sources=_CREATURES),
    "creature-val": SetSpec(_build_creatures("creature-val"), sources=_CREATURES),
    "creature-test": SetSpec(_build_creatures("creature-test"), sources=_CREATURES),
    # Real rigged characters from public repositories (data_gen/real_assets), posed by their own rigs.
    "real-val": SetSpec(_build_real("val"), sources=_REAL),
    "real-test": SetSpec(_build_real("test"), sources=_REAL),
    "real-train": SetSpec(_build_real("train"), sources=_REAL_TRAIN),
}
assert set(SETS) == set(SET_SEEDS), "every set needs a seed in SET_SEEDS"
#: Sets that ``all`` (``make reproduce``, ``make train``) leaves out: built only when named
#: (``make data SET=real-train``), so no table or summary of ``make reproduce`` reads them.
NOT_IN_ALL = ("real-train",)


def source_hash(name: str | None = None) -> str:
    """sha256 (first 16 hex digits) of the source code that defines a set (all sets if None)."""
    if name is None:
        files = set(_CORE_SOURCES).union(*(spec.sources for spec in SETS.values()))
    else:
        files = set(_CORE_SOURCES) | set(SETS[name].sources)
        for dep in SETS[name].needs:  # a set changes when a set it reads changes
            files |= set(SETS[dep].sources)
    h = hashlib.sha256()
    for rel in sorted(files):
        p = REPO_ROOT / rel
        h.update(rel.encode())
        h.update(p.read_bytes() if p.exists() else b"missing")
    return h.hexdigest()[:16]


def package_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for pkg in ("numpy", "scipy", "torch", "anny", "libigl", "trimesh", "fast-simplification"):
        try:
            out[pkg] = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def _cache_hit(out_dir: Path, expect: dict) -> bool:
    path = out_dir / "manifest.json"
    if not path.exists():
        return False
    try:
        m = json.loads(path.read_text())
    except json.JSONDecodeError:
        return False
    if any(m.get(k) != v for k, v in expect.items()):
        return False
    return all((out_dir / f).exists() for f in m.get("files", []))


def _dir_size(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file() and p.name != "manifest.json")


# Sets already checked or built in this process (a dependency is not checked twice by `all`).
_checked: set[tuple[str, str]] = set()


def build(
    name: str, preset: str | None = None, *, force: bool = False, quiet: bool = False, workers: int = 1
) -> dict:
    """Build one set (and the sets it needs) unless cached; returns its manifest.

    ``workers`` processes compute the set's items (1: all in this process); the set is the same
    for any number, and so is the manifest but for its ``workers`` and timing fields."""
    preset = preset_name(preset)
    workers = parallel.check_workers(workers)
    if name not in SETS:
        raise ValueError(f"unknown set {name!r}; choose from {sorted(SETS)} or 'all'")
    spec = SETS[name]
    for dep in spec.needs:
        if (dep, preset) not in _checked:
            build(dep, preset, force=False, quiet=quiet, workers=workers)
    out_dir = set_dir(name, preset)
    expect = {
        "set": name,
        "preset": preset,
        "seed": SET_SEEDS[name],
        "config": as_dict(data_preset(preset)),
        "source_hash": source_hash(name),
    }
    _checked.add((name, preset))
    if not force and _cache_hit(out_dir, expect):
        if not quiet:
            print(f"[data] {name} ({preset}): cache hit, {out_dir.relative_to(REPO_ROOT)}")
        return json.loads((out_dir / "manifest.json").read_text())
    if out_dir.exists():
        shutil.rmtree(out_dir)
    out_dir.mkdir(parents=True)
    if not quiet:
        print(f"[data] building {name} ({preset}, {workers} worker{'s' * (workers > 1)}) -> "
              f"{out_dir.relative_to(REPO_ROOT)}")  # fmt: skip
    t0 = time.time()
    parallel.start(workers)  # the workers import while the builder draws and builds its inputs
    counts = spec.build(out_dir, preset, SET_SEEDS[name], workers)
    files = sorted(str(p.relative_to(out_dir)) for p in out_dir.rglob("*") if p.is_file())
    manifest = dict(
        expect,
        counts=counts,
        versions=package_versions(),
        files=files,
        disk_bytes=_dir_size(out_dir),
        # Not part of the content (excluded from zptlib.io.datasets.manifest_hash, as the times).
        workers=workers,
        build_seconds=round(time.time() - t0, 1),
        built_at=time.strftime("%Y-%m-%dT%H:%M:%S"),
    )
    (out_dir / "manifest.json").write_text(json.dumps(manifest, indent=2))
    if not quiet:
        print(f"[data] {name}: {manifest['disk_bytes'] / 1e6:.1f} MB in {manifest['build_seconds']} s")
    return manifest


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m data_gen.build", description=__doc__.split("\n")[0])
    parser.add_argument("set", choices=sorted(SETS) + ["all"], help="dataset to build")
    parser.add_argument(
        "--preset", choices=PRESETS, default=None, help="fast (default, or $ZPT_PRESET) or full"
    )
    parser.add_argument("--force", action="store_true", help="rebuild even if cached")
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        metavar="N",
        help="worker processes (default 1: no pool); same data for any N",
    )
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error(f"--workers must be a positive integer (1 = no worker processes), got {args.workers}")
    names = [n for n in SETS if n not in NOT_IN_ALL] if args.set == "all" else [args.set]
    try:
        for n in names:
            build(n, args.preset, force=args.force, workers=args.workers)
    finally:
        parallel.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
