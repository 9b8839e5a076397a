"""Temporal smoothness of transferred clips: jitter, PMD and ELS with and without a temporal term.

Usage: ``python benchmarks/temporal_jitter.py [--preset full] [--characters 4] [--frame-step 2]
[--assign all|round-robin] [--clips walk run ...] [--settings none ttt8 ttt-clip ttt8-filter]
[--json logs/temporal_jitter.json]``

A few ``stylized-val`` characters (``--characters``, one per style family in turn; never a test
set), each given to :func:`zptlib.pipeline.transfer.transfer` as ``(vertices, faces)`` and prepared once
(:func:`zptlib.pipeline.transfer.prepare_character`), are posed in every frame (or every ``--frame-step``-th
frame: jitter is then per frame *step*) of the 28 test motion clips with ``root_motion=False``;
each clip's pose is resolved once (:func:`zptlib.pipeline.transfer.resolve_pose`) and shared by every
character and setting (``--assign round-robin``: clip ``i`` on character ``i mod n`` only, each clip
once, when every character on every clip is too slow). Ground truth: the character's own rig (LBS) in
the clip's poses, at zero root translation. Settings:

- ``none``: no TTT (``M`` zero-shot);
- ``ttt8``: TTT in batches of 8 frames, each from the checkpoint (the default);
- ``ttt-clip``: one TTT run over the whole clip (one adapted module per clip: no jump at all);
- ``ttt8-filter`` (derived from ``ttt8``, no extra TTT): the vertex trajectories low-passed by the
  3-tap binomial filter ``(x[t-1] + 2 x[t] + x[t+1]) / 4``, end frames kept -- a post-hoc term.

Reported per setting (each clip weighs the same, then each character): mean jitter
(:func:`zptlib.evaluation.metrics.jitter`, cm / frame^2 of the 1 m tall character) and the ground truth's own
jitter, the excess over it, the jitter of the error ``pred - gt`` (the acceleration the method adds:
flicker) overall and next to the batch boundaries of 8, PMD cm and ELS against the ground truth, the
number of (character, clip) pairs whose jitter is below ``ttt8``'s, and seconds. The JSON has every per-clip number.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass, field, replace

os.environ.setdefault("WARP_LOG_LEVEL", "error")

SETTINGS = ("none", "ttt8", "ttt-clip")
#: Derived settings: name -> (the setting it filters).
DERIVED = {"ttt8-filter": "ttt8"}


@dataclass
class ClipScore:
    """One (character, clip, setting).

    Attributes
    ----------
    jitter, gt_jitter : cm / frame^2 (1 m tall) of the transferred clip and of the LBS ground truth.
    error_jitter : the jitter of the error ``pred - gt``: the acceleration the method adds or
        removes, which the difference of the two means above can hide (a norm of a sum).
    boundary_error_jitter : the same at the inner frames next to a TTT batch boundary of 8
        (``t mod 8`` in {7, 0}), where a cold start swaps the adapted module; NaN without one.
    pmd_cm, els : against the ground truth, mean over the clip's frames.
    seconds : wall time of the transfer (0 for a derived setting).
    """

    jitter: float
    gt_jitter: float
    error_jitter: float
    boundary_error_jitter: float
    pmd_cm: float
    els: float
    seconds: float = 0.0


@dataclass
class SettingSummary:
    """Means over (character, clip) pairs of one setting.

    Attributes
    ----------
    jitter, gt_jitter, excess : cm / frame^2; ``excess = jitter - gt_jitter``.
    error_jitter, boundary_error_jitter : cm / frame^2, see :class:`ClipScore`.
    pmd_cm, els : against the ground truth.
    seconds : total wall time of the setting's transfers.
    below_ttt8 : pairs whose jitter is below ``ttt8``'s; ``pairs`` how many there are.
    """

    jitter: float
    gt_jitter: float
    excess: float
    error_jitter: float
    boundary_error_jitter: float
    pmd_cm: float
    els: float
    seconds: float
    below_ttt8: int
    pairs: int
    per_character: dict = field(default_factory=dict)


def config_of(name: str, clip_frames: int):
    """The :class:`~zptlib.pipeline.transfer.TransferConfig` of a setting for a clip of ``clip_frames`` frames."""
    from zptlib.pipeline.transfer import TransferConfig

    base = TransferConfig(root_motion=False)
    if name == "none":
        return replace(base, ttt=False)
    if name == "ttt8":
        return replace(base, ttt_batch=8)
    if name == "ttt-clip":
        return replace(base, ttt_batch=max(clip_frames, 1))
    raise ValueError(f"unknown setting {name!r}; settings are {SETTINGS}")


def binomial_filter(x):
    """``(x[t-1] + 2 x[t] + x[t+1]) / 4`` along the first axis, the two end frames kept.

    Parameters
    ----------
    x : (T, V, 3) float vertex trajectories.

    Returns
    -------
    (T, V, 3) float64.
    """
    import numpy as np

    x = np.asarray(x, dtype=np.float64)
    out = x.copy()
    if len(x) >= 3:
        out[1:-1] = 0.25 * (x[:-2] + 2.0 * x[1:-1] + x[2:])
    return out


def score(pred, gt, faces, height: float, seconds: float = 0.0) -> ClipScore:
    """Jitter, PMD and ELS of a ``(T, V, 3)`` prediction against its ``(T, V, 3)`` ground truth."""
    import numpy as np

    from zptlib.evaluation.metrics import els, jitter, pmd

    pred, gt = np.asarray(pred, dtype=np.float64), np.asarray(gt, dtype=np.float64)
    err = jitter(pred - gt, height=height)
    t = np.arange(1, len(pred) - 1)  # the inner frames of JitterResult.per_frame
    at = np.isin(t % 8, (7, 0)) & (t >= 7)
    boundary = float(np.mean(np.asarray(err.per_frame)[at])) if at.any() else float("nan")
    return ClipScore(jitter(pred, height=height).cm_per_frame2, jitter(gt, height=height).cm_per_frame2,
                     err.cm_per_frame2, boundary, pmd(pred, gt, height=height).cm, els(pred, gt, faces).score,
                     seconds)  # fmt: skip


def pick_characters(chars, n: int):
    """``n`` characters spread over the style families: the first of each family in turn."""
    families: dict[str, list] = {}
    for c in chars:
        families.setdefault(c.meta.get("style_family", "?"), []).append(c)
    out, k = [], 0
    while len(out) < n and any(k < len(v) for v in families.values()):
        out += [v[k] for v in families.values() if k < len(v)][: n - len(out)]
        k += 1
    return out


def summarise(scores: dict, settings: list[str]) -> dict[str, SettingSummary]:
    """``scores[character][clip][setting] -> ClipScore`` into one :class:`SettingSummary` per setting."""
    import numpy as np

    out = {}
    for s in settings:
        per_char = {}
        below = pairs = 0
        for name, clips in scores.items():
            rows = [clips[c][s] for c in clips]
            per_char[name] = {k: float(np.mean([getattr(r, k) for r in rows]))
                              for k in ("jitter", "gt_jitter", "error_jitter", "pmd_cm", "els")}  # fmt: skip
            per_char[name]["boundary_error_jitter"] = float(
                np.nanmean([r.boundary_error_jitter for r in rows])
            )
            per_char[name]["seconds"] = float(sum(r.seconds for r in rows))
            if "ttt8" in clips[next(iter(clips))]:
                below += sum(clips[c][s].jitter < clips[c]["ttt8"].jitter for c in clips)
            pairs += len(rows)

        def mean(k):
            return float(np.mean([v[k] for v in per_char.values()]))

        seconds = float(sum(v["seconds"] for v in per_char.values()))
        out[s] = SettingSummary(mean("jitter"), mean("gt_jitter"), mean("jitter") - mean("gt_jitter"),
                                mean("error_jitter"), mean("boundary_error_jitter"), mean("pmd_cm"), mean("els"),
                                seconds, below, pairs, per_char)  # fmt: skip
    return out


def table(summary: dict[str, SettingSummary]) -> str:
    """The printed (and docs/temporal.md) table."""
    ref = summary.get("ttt8")
    lines = [f"{'setting':>12} {'jitter':>7} {'GT':>7} {'excess':>7} {'J vs ttt8':>9} {'err J':>7} "
             f"{'at bound':>8} {'PMD cm':>7} {'PMD vs ttt8':>11} {'ELS':>7} {'below ttt8':>10} {'s':>6}"]  # fmt: skip
    for s, r in summary.items():
        dj = f"{100 * (r.jitter / ref.jitter - 1):+.2f} %" if ref else ""
        dp = f"{100 * (r.pmd_cm / ref.pmd_cm - 1):+.2f} %" if ref else ""
        lines.append(f"{s:>12} {r.jitter:7.4f} {r.gt_jitter:7.4f} {r.excess:7.4f} {dj:>9} {r.error_jitter:7.4f} "
                     f"{r.boundary_error_jitter:8.4f} {r.pmd_cm:7.3f} "
                     f"{dp:>11} {r.els:7.4f} {f'{r.below_ttt8}/{r.pairs}':>10} {r.seconds:6.0f}")  # fmt: skip
    return "\n".join(lines)


def main() -> None:
    import numpy as np
    import torch

    from zptlib.io.datasets import load_character_set, load_motions
    from zptlib.core.pose import pose_character
    from zptlib.pipeline.transfer import load_models, prepare_character, resolve_pose, transfer

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="full")
    ap.add_argument(
        "--set", default="stylized-val", help="a validation set (choices are never made on *-test)"
    )
    ap.add_argument("--characters", type=int, default=4)
    ap.add_argument("--frame-step", dest="frame_step", type=int, default=2)
    ap.add_argument("--clips", nargs="*", default=None, help="clip names (default: all 28)")
    ap.add_argument("--settings", nargs="*", default=list(SETTINGS) + list(DERIVED))
    ap.add_argument(
        "--assign",
        choices=("all", "round-robin"),
        default="all",
        help="every character on every clip, or clip i on character i mod n (each clip once)",
    )
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", default=None)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if args.set.endswith("-test"):
        ap.error("choices are made on a validation set, never on a *-test set")
    if args.frame_step < 1 or args.characters < 1:
        ap.error("--frame-step and --characters must be >= 1")
    unknown = set(args.settings) - set(SETTINGS) - set(DERIVED)
    if unknown:
        ap.error(f"unknown settings {sorted(unknown)}; settings are {SETTINGS + tuple(DERIVED)}")
    torch.set_num_threads(args.threads)
    run = [
        s
        for s in SETTINGS
        if s in args.settings or any(DERIVED[d] == s for d in args.settings if d in DERIVED)
    ]
    derived = [d for d in DERIVED if d in args.settings]
    shown = [s for s in SETTINGS if s in args.settings] + derived

    models = load_models()
    motions = load_motions(args.preset)
    if args.clips:
        missing = set(args.clips) - {m.name for m in motions}
        if missing:
            ap.error(f"unknown clips {sorted(missing)}")
        motions = [m for m in motions if m.name in args.clips]
    chars = pick_characters(
        load_character_set(args.set, args.preset, samples=False).characters, args.characters
    )
    t0 = time.perf_counter()
    sources = {}
    for m in motions:  # character-independent: once per clip
        idx = np.arange(0, len(m.poses), args.frame_step)
        sources[m.name] = resolve_pose(m.name, frames=idx, prior=models.prior, seed=args.seed)
    print(f"{len(motions)} clips ({sum(s.num_frames for s in sources.values())} frames, every "
          f"{args.frame_step}-th) resolved in {time.perf_counter() - t0:.0f} s; characters "
          f"{[c.name for c in chars]}; settings {shown}", flush=True)  # fmt: skip

    out = {"command": "python benchmarks/temporal_jitter.py " + " ".join(sys.argv[1:]), "set": args.set,
           "frame_step": args.frame_step, "assign": args.assign, "threads": args.threads, "characters": {},
           "summary": {}}  # fmt: skip
    scores: dict = {}
    for ci, ch in enumerate(chars):
        t = time.perf_counter()
        prepared = prepare_character((ch.vertices, ch.faces), config=config_of("none", 1), models=models)
        prep_s = time.perf_counter() - t
        h = float(ch.height)
        scores[ch.name] = {}
        mine = [m for i, m in enumerate(motions)
                if args.assign == "all" or i % len(chars) == ci]  # fmt: skip
        for m in mine:
            src = sources[m.name]
            with torch.no_grad():
                gt = pose_character(ch, src.poses).vertices.numpy()
            row = {}
            preds = {}
            for s in run:
                ts = time.perf_counter()
                cfg = config_of(s, src.num_frames)
                res = transfer(None, src, config=cfg, models=models, character=prepared, progress=False)
                preds[s] = res.vertices
                row[s] = score(res.vertices, gt, ch.faces, h, time.perf_counter() - ts)
            for d in derived:
                row[d] = score(binomial_filter(preds[DERIVED[d]]), gt, ch.faces, h)
            scores[ch.name][m.name] = {s: row[s] for s in shown}
            cells = " ".join(f"{s} {r.jitter:.4f}/{r.pmd_cm:.3f}" for s, r in scores[ch.name][m.name].items())
            print(f"{ch.name} {m.name:>16} GT {row[shown[0]].gt_jitter:.4f} {cells}", flush=True)
        out["characters"][ch.name] = {
            "family": ch.meta.get("style_family"), "vertices": int(ch.num_vertices), "height": h,
            "prepare_seconds": prep_s, "seconds": time.perf_counter() - t,
            "clips": {c: {s: vars(r) for s, r in v.items()} for c, v in scores[ch.name].items()},
        }  # fmt: skip
        summary = summarise(scores, shown)
        out["summary"] = {s: {k: v for k, v in vars(r).items()} for s, r in summary.items()}
        out["seconds"] = time.perf_counter() - t0
        print(f"after {len(scores)} character(s), {out['seconds']:.0f} s:\n{table(summary)}", flush=True)
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
