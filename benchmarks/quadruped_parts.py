"""Part accuracy and IoU of quadruped shape modules on the quadruped sets, per set and family.

Usage: ``python benchmarks/quadruped_parts.py [--preset full] [--checkpoints NAME=PATH ...]
[--sets quadruped-val hippo-test quadruped-stylized-test] [--threads 1] [--seed 0]``

For every character of every set, each shape module's code is fitted (through ``transfer``'s
on-disk fit cache, :func:`zptlib.evaluation.quadruped_tables.cached_shape_fits`), its parts predicted by ``P``
alone and refined by the registered average quadruped (:func:`zptlib.fitting.shape_fit.quadruped_parts`,
what ``transfer`` and Tab. 3 use), against the rig's own parts; the volumetric IoU of the fitted
occupancy is measured on 100,000 points. ``quadruped-val`` (training families, another seed) is the
set to choose on; ``hippo-test`` and ``quadruped-stylized-test`` (wings and antlers, test-only) are
reported only.
"""

from __future__ import annotations

import argparse
from collections import defaultdict


def main() -> None:
    import numpy as np
    import torch
    from tqdm.auto import tqdm

    from zptlib import REPO_ROOT
    from zptlib.pipeline.cli import name_value
    from zptlib.io.datasets import load_character_set
    from zptlib.core.quadruped import average_quadruped
    from zptlib.fitting.shape_fit import quadruped_parts
    from zptlib.evaluation.quadruped_tables import cached_shape_fits
    from zptlib.models.shape import load_shape_model
    from zptlib.fitting.shape_fit import volumetric_iou

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default=None, help="fast (default, or $ZPT_PRESET) or full")
    ap.add_argument("--checkpoints", nargs="+", metavar="NAME=PATH", type=name_value,
                    default=[("committed", str(REPO_ROOT / "checkpoints" / "shape_quadruped_stylized.pt"))])  # fmt: skip
    ap.add_argument("--sets", nargs="+", default=["quadruped-val", "hippo-test", "quadruped-stylized-test"])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    ckpts = dict(args.checkpoints)
    reference = average_quadruped()

    rows = []
    for set_name in args.sets:
        chars = load_character_set(set_name, args.preset, samples=False).characters
        for name, path in ckpts.items():
            model = load_shape_model(path)[0]
            fits = cached_shape_fits(path, chars, seed=args.seed)
            for c in tqdm(chars, desc=f"{name} on {set_name}", leave=False):
                truth = c.part_labels()
                alone = quadruped_parts(model, c, fits[c.name])
                refined = quadruped_parts(model, c, fits[c.name], reference=reference)
                iou = volumetric_iou(model, c, fits[c.name], seed=args.seed)
                fam = c.meta.get("family", "?")
                rows.append((set_name, name, fam, float(np.mean(alone == truth)),
                             float(np.mean(refined == truth)), iou))  # fmt: skip

    print(f"quadruped shape modules ({args.preset or 'default'} preset, seed {args.seed}): vertex part accuracy "
          "with P alone / refined by the average quadruped, and volumetric IoU")  # fmt: skip
    print(
        f"{'set':>24} {'checkpoint':>12} {'n':>3} {'P alone':>8} {'refined':>8} {'IoU':>6}   per family (refined)"
    )
    for set_name in args.sets:
        for name in ckpts:
            sub = [r for r in rows if r[0] == set_name and r[1] == name]
            fam = defaultdict(list)
            for r in sub:
                fam[r[2]].append(r[4])
            per = ", ".join(f"{f} {100 * np.mean(v):.1f}" for f, v in fam.items())
            print(f"{set_name:>24} {name:>12} {len(sub):>3} {100 * np.mean([r[3] for r in sub]):7.1f}% "
                  f"{100 * np.mean([r[4] for r in sub]):7.1f}% {np.mean([r[5] for r in sub]):6.3f}   {per}")  # fmt: skip


if __name__ == "__main__":
    main()
