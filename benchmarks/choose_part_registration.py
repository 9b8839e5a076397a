"""Choose the constants of :mod:`zptlib.fitting.part_registration` on validation characters only.

Usage: ``python benchmarks/choose_part_registration.py [--preset full] [--clothed 8] [--checkpoint ...]``

Validation characters: ``stylized-val`` (every style family) and ``--clothed`` clothed humans drawn
with a seed of their own (:func:`data_gen.clothing.sample_clothed`, seed 3517; clothed-test uses
3000, so none of them is a test character). Each character's code is fitted once
(:func:`zptlib.fitting.shape_fit.fit_shape_code`, the committed fit); then every setting below relabels it
(:func:`zptlib.fitting.shape_fit.predict_parts` with that :class:`PartRegistrationConfig`), scored by vertex
part accuracy against its own rig. Printed: the mean per set, the mean of the two sets (the
criterion: stylized and human-like characters count equally), and per family. No test set is read.
``--real`` (the default) adds the real validation characters (``real-val``, coarse parts against their
own rigs); where they disagree with the synthetic sets, real wins.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("WARP_LOG_LEVEL", "error")

#: name -> PartRegistrationConfig fields changed from the default (None: ``P`` alone).
SETTINGS = {
    "P alone": None,
    "nearest-point": "nearest",
    "default": {},
    "no human-like test": {"human_like_distance": 0.0},
    "human-like 0.8 %": {"human_like_distance": 0.008},
    "human-like 1.2 %": {"human_like_distance": 0.012},
    "1 iteration": {"iterations": 1},
    "2 iterations": {"iterations": 2},
    "human-like test only": {"prior_weight": 0.0},
    "prior weight 0.25": {"prior_weight": 0.25},
    "prior weight 0.5": {"prior_weight": 0.5},
    "prior weight 2": {"prior_weight": 2.0},
    "confidence 4 %": {"confidence": 0.04},
    "kernel 2 %": {"kernel": 0.02},
}


def main() -> None:
    import numpy as np
    import torch

    from data_gen.clothing import sample_clothed
    from zptlib import REPO_ROOT
    from zptlib.models.baselines import nearest_point_parts
    from zptlib.io.datasets import load_character_set
    from zptlib.evaluation.evaluate import character_family
    from zptlib.fitting.part_registration import PartRegistrationConfig
    from zptlib.models.shape import load_shape_model
    from zptlib.fitting.shape_fit import PartOptions, fit_shape_code, predict_parts

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", default=str(REPO_ROOT / "checkpoints" / "shape.pt"))
    ap.add_argument("--preset", default=None)
    ap.add_argument("--clothed", type=int, default=8, help="clothed validation humans")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--real", action=argparse.BooleanOptionalAction, default=True,
                    help="also report the real validation characters (real-val; real wins where they disagree)")  # fmt: skip
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    model, _ = load_shape_model(args.checkpoint)
    sets = {
        "stylized-val": [(c, character_family(c, "stylized-val"))
                         for c in load_character_set("stylized-val", args.preset, samples=False).characters],
        "clothed-val": [(c, "clothed") for c in sample_clothed(args.clothed, 3517)],
    }  # fmt: skip
    acc = {name: {s: [] for s in sets} for name in SETTINGS}
    fams = {s: [f for _, f in cs] for s, cs in sets.items()}
    for s, cs in sets.items():
        for c, fam in cs:
            fit = fit_shape_code(model, c, seed=0)
            gt = c.part_labels()
            line = []
            for name, change in SETTINGS.items():
                if change == "nearest":
                    lab = nearest_point_parts(c).labels
                else:
                    reg = None if change is None else PartRegistrationConfig(**change)
                    lab = predict_parts(
                        model, c, fit, options=PartOptions(refine=change is not None, registration=reg)
                    ).labels
                acc[name][s].append(100 * float(np.mean(lab == gt)))
                line.append(f"{acc[name][s][-1]:.1f}")
            print(c.name, fam, " ".join(line), flush=True)
    print(
        f"{'setting':>20}  " + "  ".join(f"{s:>12}" for s in sets) + "      mean  | per family (stylized-val)"
    )
    for name in SETTINGS:
        means = [float(np.mean(acc[name][s])) for s in sets]
        fam_cells = ", ".join(
            f"{f} {np.mean([a for a, g in zip(acc[name]['stylized-val'], fams['stylized-val']) if g == f]):.1f}"
            for f in sorted(set(fams["stylized-val"]))
        )
        print(
            f"{name:>20}  "
            + "  ".join(f"{m:11.2f}%" for m in means)
            + f"  {np.mean(means):7.2f}%  | {fam_cells}"
        )
    if args.real:
        from zptlib.evaluation.real_eval import parts_report, validation_targets

        targets = validation_targets(args.preset)
        racc = {name: [] for name in SETTINGS}
        for t in targets:
            fit = fit_shape_code(model, t, seed=0)
            for name, change in SETTINGS.items():
                if change == "nearest":
                    lab = nearest_point_parts(t.vertices.astype(np.float64)).labels
                else:
                    reg = None if change is None else PartRegistrationConfig(**change)
                    lab = predict_parts(
                        model, t, fit, options=PartOptions(refine=change is not None, registration=reg)
                    ).labels
                racc[name].append(t.accuracy(lab))
        print(
            f"real-val ({len(targets)} bipeds and creatures): coarse part accuracy; real wins where it disagrees"
        )
        print(parts_report(racc, targets))


if __name__ == "__main__":
    main()
