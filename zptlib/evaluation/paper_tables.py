"""The paper's Tables 1, 2 and 4 re-made on our data, computed from the committed checkpoints.

- **Tab. 1** (:func:`tab1`): pose transfer, PMD (cm, 1 m tall) and ELS, on clothed-test (the
  paper's MGN) and stylized-test (its Mixamo), per stylized family too (:func:`tab1_families`):
  doing nothing, (a) skinning transfer, (b) a part-level network standing for NBS and SPT,
  (c) ours without test-time training (and (c'), its joints turned by the pose code's decoded
  rotations instead of the source's measured ones: the paper's interface), (d) ours with the paper's
  recipe (the pose module trained on humans only), and ours (the committed modules with test-time
  training).
- **Tab. 2** (:func:`tab2`): part accuracy of nearest-point labels, the shape module with ``P``
  supervised on humans only (the paper's recipe), without the inverse MLP, ``P`` alone, the shape
  module alone, and ours (``P`` fused with the pose module's blend weights, :data:`PART_FUSION`).
- **Tab. 4** (:func:`tab4`): the ablation: ours without the inverse MLP (a shape module without
  ``Q`` and a pose module trained on its codes), without ``L_v`` in test-time training, and ours;
  then the learned-transform module (e) with test-time training, with and without ``L_v``
  (:data:`TAB4_TRANSFORM_NET_ROWS`): ours moves each part rigidly about its joint, so ``L_v`` has
  little to keep there; (e)'s per-point transforms can shrink or swell a part.

Every row carries the mean over characters, the standard deviation, a 95 % bootstrap interval
over characters (:func:`zptlib.evaluation.metrics.bootstrap_mean`) and the paired gap to ours with its own
interval, so "ours is ahead" can be read as "the interval of the gap excludes 0". The paper's
numbers stand beside, labelled as what they are: reference values measured on other data.

What is evaluated per preset is a :class:`PaperTablesConfig` (:data:`CONFIGS`); test-time training
costs about half a second per (character, pose), so the tables use a rotated subset of the frames
(:func:`zptlib.evaluation.evaluate.frame_slots`), the same pairs for every row. The evaluations are cached per
process: Tab. 1 and Tab. 4 share the "ours" runs, the shape table and Tab. 2 share the fits.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from zptlib import REPO_ROOT
from zptlib.evaluation.metrics import MeanInterval, bootstrap_mean
from zptlib.models.pose_deform import COMMITTED_CHECKPOINTS
from zptlib.core.presets import preset_name
from zptlib.models.shape import COMMITTED_CHECKPOINTS as SHAPE_CHECKPOINTS
from zptlib.evaluation.tables import RESULTS, Column, Table, fixed, percent, gap_text, interval_text

__all__ = ["PaperTablesConfig", "CONFIGS", "paper_config", "PoseRowSpec", "POSE_ROWS", "TAB1_ROWS", "TAB4_ROWS",
           "TAB4_TRANSFORM_NET_ROWS", "POSE_CHECKPOINTS", "SHAPE_MODELS", "NEAREST_POINT", "PAPER_SETS",
           "shape_rows", "pose_codes", "row_ttt_config", "pose_results", "tab1", "tab1_families",
           "tab1_per_character", "tab2", "tab4", "figures", "ordering", "ALTERNATIVES", "VOLUME_PAIRS"]  # fmt: skip

CHECKPOINTS = REPO_ROOT / "checkpoints"

#: Our test sets and the paper's sets they stand for.
PAPER_SETS = {"clothed-test": "MGN", "stylized-test": "Mixamo"}


@dataclass(frozen=True)
class PaperTablesConfig:
    """What the paper's tables evaluate.

    Attributes
    ----------
    preset : data preset of the test sets.
    frames_per_motion : evaluation frames per test motion (rotated over the motions); every row
        of Tab. 1 and Tab. 4 sees the same pairs.
    ttt_batch : poses adapted together in one test-time training run.
    resamples : bootstrap draws of the intervals.
    seed : seeds the shape fits, the test-time training and the bootstrap.
    """

    preset: str = "full"
    frames_per_motion: int = 1
    ttt_batch: int = 64
    resamples: int = 2000
    seed: int = 0


#: Per preset: fast (7 stylized and 4 clothed characters, 6 motions x 2 frames) runs in minutes;
#: full (28 + 16 characters, the 28 motions x 1 frame, 784 + 448 pairs) in about an hour.
CONFIGS = {"fast": PaperTablesConfig(preset="fast", frames_per_motion=2), "full": PaperTablesConfig()}


def paper_config(preset: str | None = None, config: PaperTablesConfig | None = None) -> PaperTablesConfig:
    """``config`` if given, else the :class:`PaperTablesConfig` of a preset (default: the one in force)."""
    return config if config is not None else CONFIGS[preset_name(preset)]


# --------------------------------------------------------------------------------------------------
# Shape evaluations (shared with zptlib.evaluation.reproduce's shape tables)
# --------------------------------------------------------------------------------------------------

#: The shape-module rows: label -> committed checkpoint file; the last is the committed module.
SHAPE_MODELS = {
    label: SHAPE_CHECKPOINTS[short]
    for label, short in (
        ("P on humans only (paper's recipe)", "humans-only P"),
        ("w/o inverse MLP", "w/o inv"),
        ("ours, P fine-tuned on synthetic characters only", "synthetic P"),
        ("ZPT shape module (full)", "full"),
    )
}
#: Shape-module rows whose ``P`` is fused with the blend weights of the pose module that reads
#: their codes (``predict_parts(fuse=)``, a deviation from the paper): row label -> key of
#: :data:`POSE_CHECKPOINTS`. The paper's recipe keeps ``P`` alone.
PART_FUSION = {"w/o inverse MLP": "w/o inv", "ours, P fine-tuned on synthetic characters only": "ours",
               "ZPT shape module (full)": "ours"}  # fmt: skip
NEAREST_POINT = "nearest-point transfer (NBS-like baseline)"
OURS_SHAPE = "ZPT shape module (full)"
#: Tab. 2's row of the committed module's part head alone, without the human-like test.
OURS_HEAD_ALONE = "ZPT shape module, P alone (no human-like test)"
#: Tab. 2's row of the committed shape module without the pose module's blend weights.
OURS_SHAPE_ALONE = "ZPT shape module, P + human-like test (no blend-weight fusion)"


def _shape_checkpoints(checkpoints: dict[str, Path] | None) -> dict[str, Path]:
    found = checkpoints or {k: CHECKPOINTS / f for k, f in SHAPE_MODELS.items()}
    missing = [str(p) for p in found.values() if not Path(p).exists()]
    if missing:
        raise FileNotFoundError(f"committed shape checkpoints missing: {missing}")
    return found


@functools.lru_cache(maxsize=32)
def _shape_row(preset: str, label: str, path: str, set_name: str, seed: int):
    from zptlib.evaluation.evaluate import evaluate_sets

    blend = {label: CHECKPOINTS / POSE_CHECKPOINTS[PART_FUSION[label]]} if label in PART_FUSION else None
    rows = evaluate_sets({label: path}, sets=(set_name,), preset=preset, seed=seed, blend_checkpoints=blend,
                         progress=True)  # fmt: skip
    return rows[1]


@functools.lru_cache(maxsize=8)
def _nearest_row(preset: str, set_name: str):
    from zptlib.evaluation.evaluate import evaluate_sets

    return evaluate_sets({}, sets=(set_name,), preset=preset)[0]


def shape_rows(
    preset: str, checkpoints: dict[str, Path] | None = None, sets=("stylized-test",), seed: int = 0
):
    """:func:`zptlib.evaluation.evaluate.evaluate_sets` rows (nearest-point first, then each checkpoint; default
    :data:`SHAPE_MODELS`), each evaluated once per process, checkpoint and set (the fits are the
    slow part: the shape tables, Tab. 2 and the pose rows share them)."""
    found = _shape_checkpoints(checkpoints)
    out = []
    for s in sets:
        out.append(_nearest_row(preset, s))
        out += [_shape_row(preset, k, str(Path(v).resolve()), s, seed) for k, v in found.items()]
    return out


@functools.lru_cache(maxsize=4)
def pose_codes(preset: str, seed: int = 0):
    """Pose codes of every evaluation frame, fitted on the posed source avatar (one source avatar
    for every test set): :func:`zptlib.evaluation.evaluate.source_pose_codes`."""
    from zptlib.io.datasets import load_eval_pairs
    from zptlib.evaluation.evaluate import source_pose_codes

    return source_pose_codes(load_eval_pairs("humans-test", preset), seed=seed)


# --------------------------------------------------------------------------------------------------
# Pose rows
# --------------------------------------------------------------------------------------------------

#: The pose modules of the rows: name -> committed file.
POSE_CHECKPOINTS = COMMITTED_CHECKPOINTS


@dataclass(frozen=True)
class PoseRowSpec:
    """One row of Tab. 1 or Tab. 4.

    Attributes
    ----------
    key : short name (CSV ``method_key``).
    label : the row's name in the tables.
    checkpoint : key of :data:`POSE_CHECKPOINTS` (the pose module; its shape module is the one
        stored in its config).
    method : the :func:`zptlib.evaluation.evaluate.evaluate_pose_deformation` method.
    paper : set -> the paper's numbers for its counterpart (text), when it has one.
    rotations : what turns a kinematic module's joints: ``"measured"``, the source's own rotations
        read off the posed source avatar (:attr:`~zptlib.fitting.pose_fit.PoseFit.measured_poses`), or
        ``"decoded"``, their decoding from the fitted pose code (the paper's interface: the pose
        reaches ``M`` only through the 32 numbers). Modules with a learned transform net always
        read the code.
    """

    key: str
    label: str
    checkpoint: str
    method: str
    paper: tuple[tuple[str, str], ...] = ()
    rotations: str = "measured"

    def __post_init__(self):
        if self.rotations not in ("measured", "decoded"):
            raise ValueError(f"rotations must be 'measured' or 'decoded', got {self.rotations!r}")


POSE_ROWS = {
    r.key: r
    for r in (
        PoseRowSpec("nothing", "do nothing (rest pose)", "ours", "do nothing"),
        PoseRowSpec("skinning", "(a) skinning transfer", "ours", "skinning transfer"),
        PoseRowSpec("part_level", "(b) part-level network (NBS/SPT family)", "part-level", "part-level",
                    (("clothed-test", "NBS 1.33 / 0.70, SPT 1.82 / 0.85"),
                     ("stylized-test", "NBS 7.04 / 0.66, SPT 5.29 / 0.59"))),
        PoseRowSpec("ours_no_ttt", "(c) ours w/o test-time training", "ours", "ours"),
        PoseRowSpec("decoded_no_ttt", "(c') ours w/o TTT, joints turned by the pose code's decoded rotations "
                    "(the paper's interface)", "ours", "ours", rotations="decoded"),
        PoseRowSpec("transform_net", "(e) ours with the learned transforms T(s, m), w/o TTT", "transform net", "ours"),
        PoseRowSpec("paper_recipe", "(d) ours, paper's recipe (pose module on humans only) + TTT", "paper recipe",
                    "ours + TTT", rotations="decoded"),
        PoseRowSpec("wo_inv", "ours w/o inverse MLP", "w/o inv", "ours + TTT",
                    (("clothed-test", "1.26 / 0.88"),)),
        PoseRowSpec("wo_v", "ours w/o L_v (volume loss)", "ours", "ours + TTT w/o v",
                    (("clothed-test", "1.02 / 0.88"),)),
        PoseRowSpec("ours", "**ours** (+ TTT)", "ours", "ours + TTT",
                    (("clothed-test", "ZPT 0.99 / 0.89"), ("stylized-test", "ZPT 5.06 / 0.88"))),
        PoseRowSpec("transform_net_wo_v", "(e) learned transforms T(s, m) + TTT w/o L_v (volume loss)",
                    "transform net", "ours + TTT w/o v"),
        PoseRowSpec("transform_net_ttt", "(e) learned transforms T(s, m) + TTT", "transform net", "ours + TTT"),
    )
}  # fmt: skip
TAB1_ROWS = (
    "nothing",
    "skinning",
    "part_level",
    "ours_no_ttt",
    "decoded_no_ttt",
    "transform_net",
    "paper_recipe",
    "ours",
)
TAB4_ROWS = ("wo_inv", "wo_v", "ours")
#: Tab. 4's rows of the learned-transform module (e) (Tab. 1's ``transform_net``) with test-time
#: training, without and with ``L_v``: the volume ablation on a module whose parts can change volume.
#: Written after :data:`TAB4_ROWS` in Tab. 4 only (not in ``per_character`` or the figures).
TAB4_TRANSFORM_NET_ROWS = ("transform_net_wo_v", "transform_net_ttt")
#: Tab. 4's ``L_v`` ablations: the row without ``L_v`` -> the same module's row with it.
VOLUME_PAIRS = {"wo_v": "ours", "transform_net_wo_v": "transform_net_ttt"}
#: Tab. 1's alternatives to ours, (a)-(d).
ALTERNATIVES = ("skinning", "part_level", "ours_no_ttt", "paper_recipe")


def row_ttt_config(key: str, base=None):
    """The :class:`~zptlib.fitting.ttt.TTTConfig` a row's test-time training runs with (None for a
    row without TTT): ``base`` (default: the committed ``TTTConfig()``) with the volume term on for
    ``"ours + TTT"`` and off for ``"ours + TTT w/o v"``, every other setting as ``base``. Handed to
    :func:`zptlib.evaluation.evaluate.evaluate_pose_deformation` as its ``ttt_config``."""
    return _method_ttt_config(POSE_ROWS[key].method, base)


def _method_ttt_config(method: str, base=None):
    import dataclasses

    from zptlib.evaluation.evaluate import TTT_METHODS
    from zptlib.fitting.ttt import TTTConfig

    if method not in TTT_METHODS:
        return None
    return dataclasses.replace(base if base is not None else TTTConfig(), use_volume=method == "ours + TTT")


def _pose_checkpoint_paths(checkpoints: dict[str, Path] | None) -> dict[str, Path]:
    found = {k: CHECKPOINTS / f for k, f in POSE_CHECKPOINTS.items()}
    found.update({k: Path(v) for k, v in (checkpoints or {}).items()})
    return found


@functools.lru_cache(maxsize=16)
def _source_fit(shape_path: str, preset: str, seed: int):
    from zptlib.io.datasets import load_eval_pairs
    from zptlib.models.shape import load_shape_model
    from zptlib.fitting.shape_fit import fit_shape_code

    return fit_shape_code(
        load_shape_model(shape_path)[0], load_eval_pairs("humans-test", preset).source, seed=seed
    )


@functools.lru_cache(maxsize=8)
def _pairs(set_name: str, preset: str):
    from zptlib.io.datasets import load_eval_pairs

    return load_eval_pairs(set_name, preset)  # its ground truth is cached inside, shared by the methods


@functools.lru_cache(maxsize=64)
def _evaluate(
    config: PaperTablesConfig, set_name: str, checkpoint: str, method: str, rotations: str = "measured"
):
    """One method of one pose module on one set, cached per process: Tab. 1 and Tab. 4 share the
    "ours" run, and the fits and part labels come from the shape evaluation when it has them
    (``rotations``: :attr:`PoseRowSpec.rotations`)."""
    from zptlib.evaluation.evaluate import (
        PART_LEVEL,
        PoseEvalConfig,
        PrecomputedFits,
        evaluate_pose_deformation,
    )
    from zptlib.models.pose_deform import load_pose_deform
    from zptlib.models.shape import load_shape_model

    model, ck = load_pose_deform(checkpoint)
    shape_path = (REPO_ROOT / ck["config"]["shape_checkpoint"]).resolve()
    shape_model = load_shape_model(shape_path)[0]
    fits, labels = {}, {}
    if method not in ("do nothing", "skinning transfer"):
        for label, file in SHAPE_MODELS.items():
            if (CHECKPOINTS / file).resolve() == shape_path:
                r = _shape_row(config.preset, label, str(shape_path), set_name, config.seed)
                fits = {e.name: e.fit for e in r.evaluations}
                labels = {e.name: e.labels for e in r.evaluations}
    source_fit = _source_fit(str(shape_path), config.preset, config.seed) if "TTT" in method else None
    ttt_config = _method_ttt_config(method)
    fit = pose_codes(config.preset, config.seed)
    eval_config = PoseEvalConfig(methods=(method,), seed=config.seed, frames_per_motion=config.frames_per_motion,
                                 ttt_config=ttt_config, ttt_batch=config.ttt_batch, progress=True)  # fmt: skip
    (row,) = evaluate_pose_deformation(
        _pairs(set_name, config.preset), model, shape_model, fit.codes, config=eval_config,
        precomputed=PrecomputedFits(shape_fits=fits, part_labels=labels, source_fit=source_fit),
        source_poses=fit.measured_poses if rotations == "measured" else None,
        part_model=model if method == PART_LEVEL else None,
    )  # fmt: skip
    return row


def pose_results(
    config: PaperTablesConfig, set_name: str, keys=TAB1_ROWS, checkpoints: dict[str, Path] | None = None
):
    """The :class:`~zptlib.evaluation.evaluate.PoseMethodRow` of each row key (:data:`POSE_ROWS`) on one set.

    ``checkpoints`` overrides files of :data:`POSE_CHECKPOINTS` (a perturbed copy, say); a missing
    file is an error, not a shorter table.
    """
    paths = _pose_checkpoint_paths(checkpoints)
    missing = sorted(
        {str(paths[POSE_ROWS[k].checkpoint]) for k in keys if not paths[POSE_ROWS[k].checkpoint].exists()}
    )
    if missing:
        raise FileNotFoundError(f"committed pose checkpoints missing: {missing}")
    out = {}
    for k in keys:
        spec = POSE_ROWS[k]
        # The references do not read a pose module: one run serves every checkpoint.
        ckpt = "ours" if spec.method in ("do nothing", "skinning transfer") else spec.checkpoint
        rot = "measured" if spec.method in ("do nothing", "skinning transfer") else spec.rotations
        out[k] = _evaluate(config, set_name, str(paths[ckpt].resolve()), spec.method, rot)
    return out


# --------------------------------------------------------------------------------------------------
# Tables
# --------------------------------------------------------------------------------------------------


def _interval(values, config: PaperTablesConfig) -> MeanInterval:
    return bootstrap_mean(values, resamples=config.resamples, seed=config.seed)


def _pose_table_rows(config: PaperTablesConfig, keys, sets, checkpoints) -> list[dict]:
    rows = []
    for set_name in sets:
        res = pose_results(config, set_name, tuple(dict.fromkeys((*keys, "ours"))), checkpoints)
        ours = res["ours"]
        o_pmd = np.array([c.pmd_cm for c in ours.per_character])
        o_els = np.array([c.els for c in ours.per_character])
        for k in keys:
            r, spec = res[k], POSE_ROWS[k]
            pmd = np.array([c.pmd_cm for c in r.per_character])
            els = np.array([c.els for c in r.per_character])
            row = {"set": set_name, "paper_set": PAPER_SETS.get(set_name, "-"), "method": spec.label, "method_key": k,
                   "characters": r.characters, "pairs": int(sum(c.per_pose_pmd_cm.size for c in r.per_character)),
                   "paper": dict(spec.paper).get(set_name)}  # fmt: skip
            row.update(
                pose_statistics(
                    pmd, els, lambda v: _interval(v, config), None if k == "ours" else (o_pmd, o_els)
                )
            )
            rows.append(row)
    return rows


def pose_statistics(pmd, els, interval, ours=None) -> dict:
    """The statistics of a Tab. 1-style row: PMD's and ELS's mean, sd and 95 % interval over characters
    and, given ``ours`` (ours' per-character PMD and ELS on the same characters), the paired gaps to it.

    Parameters
    ----------
    pmd, els : (C,) float per-character PMD (cm) and ELS.
    interval : callable ``values -> MeanInterval`` (:func:`zptlib.evaluation.metrics.bootstrap_mean`).
    ours : optional ``(pmd (C,), els (C,))`` of ours.

    Returns
    -------
    dict of the ``pmd_*``, ``els_*`` (and ``d_pmd*``, ``d_els*``) columns of :func:`_pose_columns`.
    """
    ip, ie = interval(pmd), interval(els)
    row = {"pmd_cm": ip.mean, "pmd_sd": ip.sd, "pmd_low": ip.low, "pmd_high": ip.high, "pmd_ci": interval_text(ip, 2),
           "els": ie.mean, "els_sd": ie.sd, "els_low": ie.low, "els_high": ie.high, "els_ci": interval_text(ie, 3)}  # fmt: skip
    if ours is not None:
        gp, ge = interval(pmd - ours[0]), interval(els - ours[1])
        row.update(d_pmd=gp.mean, d_pmd_low=gp.low, d_pmd_high=gp.high, d_pmd_text=gap_text(gp, 2),
                   d_els=ge.mean, d_els_low=ge.low, d_els_high=ge.high, d_els_text=gap_text(ge, 3))  # fmt: skip
    return row


def _pose_columns() -> list[Column]:
    return [
        Column("set", "set"),
        Column("paper_set", "paper's set"),
        Column("method", "method"),
        Column("method_key", "key", markdown=False),
        Column("characters", "characters"),
        Column("pairs", "pairs", markdown=False),
        *statistics_columns(),
        Column("paper", "paper PMD / ELS (other data)"),
    ]


def statistics_columns() -> list[Column]:
    """The columns of :func:`pose_statistics`: PMD and ELS with sd and interval, the gaps to ours."""
    return [
        Column("pmd_cm", "PMD cm", fixed(2)),
        Column("pmd_sd", "sd", fixed(2)),
        Column("pmd_low", "", csv=True, markdown=False),
        Column("pmd_high", "", csv=True, markdown=False),
        Column("pmd_ci", "95% CI", markdown=True, csv=False),
        Column("els", "ELS", fixed(3)),
        Column("els_sd", "sd", fixed(3)),
        Column("els_low", "", markdown=False),
        Column("els_high", "", markdown=False),
        Column("els_ci", "95% CI", csv=False),
        Column("d_pmd", "", markdown=False),
        Column("d_pmd_low", "", markdown=False),
        Column("d_pmd_high", "", markdown=False),
        Column("d_pmd_text", "PMD - ours [95% CI]", csv=False),
        Column("d_els", "", markdown=False),
        Column("d_els_low", "", markdown=False),
        Column("d_els_high", "", markdown=False),
        Column("d_els_text", "ELS - ours [95% CI]", csv=False),
    ]


def _pairs_text(config: PaperTablesConfig) -> str:
    return (
        f"Pairs: every test character x {config.frames_per_motion} frame(s) of each test motion, rotated over the "
        "motions (`zptlib.evaluation.evaluate.frame_slots`), the same pairs for every row; ground truth: the character posed "
        "by its own rig. PMD in cm of the character scaled to 1 m tall, ELS on its edges; mean over characters of "
        "each character's mean, standard deviation and 95 % bootstrap interval over characters "
        f"({config.resamples} draws, seed {config.seed}); the gap to ours is paired per character, and "
        "'(within spread)' marks a gap whose interval contains 0."
    )


def tab1(
    preset: str | None = None,
    checkpoints: dict[str, Path] | None = None,
    sets=tuple(PAPER_SETS),
    config: PaperTablesConfig | None = None,
) -> Table:
    """Tab. 1: pose transfer on clothed-test and stylized-test, (a)-(d) against ours."""
    config = paper_config(preset, config)
    rows = _pose_table_rows(config, TAB1_ROWS, sets, checkpoints)
    return Table(
        "tab1_pose_transfer",
        f"Tab. 1: pose transfer on unseen characters ({config.preset} preset)",
        [
            _pairs_text(config),
            "(a) the average human's nearest-point skinning weights and scaled joints, posed by LBS "
            "(`zptlib.models.baselines.skinning_transfer`); (b) one rigid transform per predicted part from the pose and "
            "shape codes (`checkpoints/part_level.pt`, trained on the data of our pose module, moving the parts of "
            "`predict_parts`, as Tab. 2's ours); (c) ours (`checkpoints/pose_kinematic.pt`) without test-time "
            "training, its joints turned by the source's rotations measured on the posed source avatar "
            "(`PoseFit.measured_poses`); (c') the same with the rotations decoded from the fitted pose code (the "
            "paper's interface: the pose reaches M only through the code); (e) "
            "`checkpoints/pose_transforms.pt`, the trained module whose blend weights ours keeps, with its learned "
            "transform net T(s, m) instead of the pose's rotations about the joints read from the weights "
            "(`zptlib.train.train_joints`), without test-time training; (d) `checkpoints/pose_transforms_humans.pt` (the "
            "paper's data: humans only) with test-time training; ours: `checkpoints/pose_kinematic.pt` "
            "with test-time training (`zptlib.fitting.ttt`, 20 iterations, L_T = 0.05 L_v + 0.01 L_e + L_dr, lr 3e-5, the "
            "measured rotations as in (c); (d), whose module reads only the code, has its pose codes fitted by L_dr "
            "beside the weights).",
            "The paper's column is its Tab. 1 on MGN (for clothed-test) and Mixamo (for stylized-test): reference "
            "numbers on other data, to compare orderings, not values. Its supervised SPT*(full): MGN 1.62 / 0.86, "
            "Mixamo 3.05 / 0.61.",
        ],
        _pose_columns(),
        rows,
        ordering(rows),
    )


def ordering(
    rows: list[dict], alternatives=ALTERNATIVES, sets=("stylized-test",), among: str = "(a)-(d)"
) -> list[str]:
    """What the rows say about the issue's claim: on ``sets`` ours best on PMD and on ELS among
    ``alternatives``, each gap outside its spread. Written from the numbers, whatever they are."""
    lines = []
    for set_name in sets:
        alt = [r for r in rows if r["set"] == set_name and r["method_key"] in alternatives]
        if not alt:
            continue
        for metric, better, fmt in (("pmd", "lower", 2), ("els", "higher", 3)):
            sign = 1.0 if better == "lower" else -1.0  # sign * (alternative - ours) > 0: ours ahead

            def ahead(r, m=metric, sg=sign):
                return min(sg * r[f"d_{m}_low"], sg * r[f"d_{m}_high"]) > 0

            worse = [r for r in alt if sign * r[f"d_{metric}"] < 0]
            behind = [r for r in alt if not ahead(r)]
            name = metric.upper()
            if not behind:
                lines.append(
                    f"- {set_name}, {name}: ours is best among {among}, every gap outside its spread."
                )
            else:
                parts = [f"{r['method']} {r[f'd_{metric}']:+.{fmt}f} [{r[f'd_{metric}_low']:+.{fmt}f}, "
                         f"{r[f'd_{metric}_high']:+.{fmt}f}]" for r in behind]  # fmt: skip
                state = "not best" if worse else "best, but not outside the spread of every gap"
                lines.append(
                    f"- {set_name}, {name} ({better} is better; row - ours): ours is {state}; "
                    + "; ".join(parts)
                    + "."
                )
    return lines


def tab1_families(preset: str | None = None, checkpoints: dict[str, Path] | None = None,
                  set_name: str = "stylized-test", config: PaperTablesConfig | None = None) -> Table:  # fmt: skip
    """Tab. 1 per style family on ``set_name``: mean PMD / ELS per family for every row."""
    config = paper_config(preset, config)
    res = pose_results(config, set_name, TAB1_ROWS, checkpoints)
    order = list(res["ours"].family_means())
    rows = []
    for k in TAB1_ROWS:
        fm = res[k].family_means()
        row = {"method": POSE_ROWS[k].label, "method_key": k, "all": res[k].pmd_cm, "all_els": res[k].els}
        for f in order:
            row[f], row[f + "_els"] = fm[f]
        rows.append(row)
    counts = {f: sum(c.family == f for c in res["ours"].per_character) for f in order}
    cols = [Column("method", "method"), Column("method_key", "key", markdown=False),
            Column("all", "all PMD", fixed(2)), Column("all_els", "ELS", fixed(3))]  # fmt: skip
    for f in order:
        cols += [Column(f, f"{f} PMD", fixed(2)), Column(f + "_els", "ELS", fixed(3))]
    return Table(
        "tab1_families",
        f"Tab. 1 per style family on {set_name} ({config.preset} preset)",
        [
            "Mean PMD (cm, 1 m tall) and ELS per style family, the pairs and rows of Tab. 1; characters per family: "
            + ", ".join(f"{f} {n}" for f, n in counts.items())
            + ". The mannequin family is test-only."
        ],
        cols,
        rows,
    )


def tab1_per_character(preset: str | None = None, checkpoints: dict[str, Path] | None = None,
                       config: PaperTablesConfig | None = None) -> Table:  # fmt: skip
    """Every character's mean PMD and ELS for every row of Tab. 1 and Tab. 4 (the scatter of
    ``notebooks/07_results.ipynb``)."""
    config = paper_config(preset, config)
    keys = tuple(dict.fromkeys(TAB1_ROWS + TAB4_ROWS))
    rows = []
    for set_name in PAPER_SETS:
        res = pose_results(config, set_name, keys, checkpoints)
        for k in keys:
            for c in res[k].per_character:
                rows.append({"set": set_name, "character": c.name, "family": c.family, "method_key": k,
                             "pmd_cm": c.pmd_cm, "els": c.els, "ttt_seconds": c.ttt_seconds})  # fmt: skip
    return Table(
        "per_character",
        f"Per-character results of Tab. 1 and Tab. 4 ({config.preset} preset)",
        [_pairs_text(config), "`ttt_seconds`: wall time of test-time training over the character's pairs."],
        [
            Column("set", "set"),
            Column("character", "character"),
            Column("family", "family"),
            Column("method_key", "method"),
            Column("pmd_cm", "PMD cm", fixed(2)),
            Column("els", "ELS", fixed(3)),
            Column("ttt_seconds", "TTT s", fixed(1)),
        ],  # fmt: skip
        rows,
    )


def tab4(
    preset: str | None = None,
    checkpoints: dict[str, Path] | None = None,
    sets=tuple(PAPER_SETS),
    config: PaperTablesConfig | None = None,
) -> Table:
    """Tab. 4: the ablation on clothed-test and stylized-test: w/o inv, w/o v, ours, then module (e)
    with test-time training without and with ``L_v``; each w/o-``L_v`` row also carries its paired
    gap to the same module with ``L_v`` (:data:`VOLUME_PAIRS`, CSV columns ``d_*_lv``)."""
    config = paper_config(preset, config)
    keys = TAB4_ROWS + TAB4_TRANSFORM_NET_ROWS
    rows = _pose_table_rows(config, keys, sets, checkpoints)
    effect = []
    for set_name in sets:
        res = pose_results(
            config, set_name, tuple(dict.fromkeys((*keys, *VOLUME_PAIRS.values()))), checkpoints
        )
        parts = []
        for wo, with_v in VOLUME_PAIRS.items():
            row = next(r for r in rows if r["set"] == set_name and r["method_key"] == wo)
            texts = []
            for metric, attr, digits in (("pmd", "pmd_cm", 2), ("els", "els", 3)):
                a = np.array([getattr(c, attr) for c in res[wo].per_character])
                b = np.array([getattr(c, attr) for c in res[with_v].per_character])
                g = _interval(a - b, config)
                row.update(
                    {f"d_{metric}_lv": g.mean, f"d_{metric}_lv_low": g.low, f"d_{metric}_lv_high": g.high}
                )
                texts.append(f"{metric.upper()} {gap_text(g, digits + 1)}")
            module = "ours" if with_v == "ours" else "(e)"
            parts.append(f"{module} " + ", ".join(texts))
        effect.append(f"- {set_name}, L_v's effect (w/o L_v - with L_v, the same module, paired per character): "
                      + "; ".join(parts) + ".")  # fmt: skip
    columns = _pose_columns() + [
        Column(f"d_{m}_lv{x}", "", markdown=False) for m in ("pmd", "els") for x in ("", "_low", "_high")
    ]
    return Table(
        "tab4_ablation",
        f"Tab. 4: ablation of the inverse MLP and the volume loss ({config.preset} preset)",
        [
            _pairs_text(config),
            "w/o inverse MLP: `checkpoints/shape_wo_inv.pt` (no Q, no L_Q) for the shape codes, parts and fits, and "
            "`checkpoints/pose_kinematic_wo_inv.pt`, the committed recipe on that module's codes (the pose "
            "module trained on them, `pose_transforms_wo_inv.pt`, made kinematic by `zptlib.train.train_joints` with that "
            "module's fitted codes; its parts fused with that pose module's blend weights); w/o L_v: the committed "
            "modules with test-time training without the volume loss; ours: the committed modules with test-time "
            "training. All three with test-time training and the joints turned by the rotations measured on the "
            "posed source avatar.",
            "(e) + TTT, with and without L_v: `checkpoints/pose_transforms.pt` (Tab. 1's (e), the learned transform net "
            "T(s, m) moving each point, no joints turned by measured rotations: it reads the pose only through the "
            "code, fitted by L_dr beside the weights as in (d)), the same test-time training as ours "
            "(`zptlib.evaluation.paper_tables.row_ttt_config`: the committed `TTTConfig`, the volume term off in the "
            "w/o L_v row, nothing else changed). Ours moves each part rigidly about its joint, so a part's volume "
            "is nearly kept without L_v; (e)'s per-point transforms can shrink or swell a part, which L_v holds.",
            "The paper's column is its Tab. 4 on MGN (other data; it has no stylized ablation).",
        ],
        columns,
        rows,
        ordering(rows, alternatives=("wo_inv", "wo_v"), sets=tuple(sets), among="the ablations") + effect,
    )


def tab2(
    preset: str | None = None,
    checkpoints: dict[str, Path] | None = None,
    sets=tuple(PAPER_SETS),
    config: PaperTablesConfig | None = None,
) -> Table:
    """Tab. 2: vertex part accuracy of nearest-point labels, P on humans only, w/o inv and ours."""
    config = paper_config(preset, config)
    paper = {NEAREST_POINT: "NBS 67.8%", OURS_SHAPE: "ZPT 86.9%"}
    rows = []
    for set_name in sets:
        res = shape_rows(config.preset, checkpoints, (set_name,), config.seed)
        label = lambda r: NEAREST_POINT if r.method == "nearest-point" else r.method  # noqa: E731
        ours = next((r for r in res if r.method == OURS_SHAPE), None)
        entries = [(label(r), r.characters, r.per_character, r is ours) for r in res]
        if ours is not None and ours.evaluations:
            head = [e.head_part_accuracy for e in ours.evaluations]
            alone = [e.shape_part_accuracy for e in ours.evaluations]
            entries.insert(len(entries) - 1, (OURS_HEAD_ALONE, ours.characters, head, False))
            entries.insert(len(entries) - 1, (OURS_SHAPE_ALONE, ours.characters, alone, False))
        for method, characters, per_character, is_ours in entries:
            acc = np.asarray(per_character, dtype=np.float64)
            iv = _interval(acc, config)
            row = {"set": set_name, "method": method, "characters": characters, "part_accuracy": iv.mean,
                   "sd": iv.sd, "low": iv.low, "high": iv.high, "ci": interval_text(iv, 1, 100.0), "worst": float(acc.min()),
                   "paper": paper.get(method) if set_name == "stylized-test" else None}  # fmt: skip
            if ours is not None and not is_ours:
                g = _interval(acc - np.asarray(ours.per_character), config)
                row.update(d=g.mean, d_low=g.low, d_high=g.high, d_text=gap_text(g, 1, 100.0))
            rows.append(row)
    return Table(
        "tab2_parts",
        f"Tab. 2: part segmentation of unseen characters ({config.preset} preset)",
        [
            "Vertex part accuracy against each character's own rig (17 parts; `predict_parts` with the fitted code); "
            "mean over characters, standard deviation, 95 % bootstrap interval over characters and worst character; "
            "the gap to ours (in percentage points) paired per character. Nearest-point: the height-scaled average "
            "human's labels (`zptlib.models.baselines.nearest_point_parts`). P on humans only: `checkpoints/"
            "shape_humans_parts.pt`, the paper's recipe (its RigNet characters had no part labels); ours: "
            "`checkpoints/shape.pt`, P also supervised by the stylized-train rigs and then fine-tuned on the embeddings of "
            "the training characters' fitted codes and of the real training characters' (real-train, with warped copies; "
            "`zptlib.train.train_parts`; 'w/o inv' on the synthetic ones only), its probabilities fused "
            "with the blend weights of the pose module that reads its codes (`checkpoints/pose_kinematic.pt`, "
            "summed per part: `zptlib.models.deform_mesh.blend_part_probabilities`, `predict_parts(fuse=)`; 'w/o inv' with "
            "`pose_kinematic_wo_inv.pt`). Every shape-module row applies `zptlib.fitting.part_registration`'s human-like "
            "test (a character shaped like the average human takes its nearest-point parts; the registration prior is "
            "off by default), except 'P alone', the committed shape module without it and without the fusion; 'no "
            "blend-weight fusion' is the shape module alone with the test. 'P fine-tuned on synthetic characters only': "
            "the committed module before real-train joined the fine-tune (`checkpoints/shape_synthetic_parts.pt`, its head "
            "alone over `shape.pt`), fused at its own weight (1/2; ours at the weight chosen on real-val, "
            "`benchmarks/choose_part_head.py`).",
            "The paper's column is its Tab. 2 on Mixamo (other data); its SPT reaches 75.6 %.",
        ],
        [
            Column("set", "set"),
            Column("method", "method"),
            Column("characters", "characters"),
            Column("part_accuracy", "part accuracy", percent),
            Column("sd", "sd", percent),
            Column("low", "", markdown=False),
            Column("high", "", markdown=False),
            Column("ci", "95% CI (%)", csv=False),
            Column("worst", "worst", percent),
            Column("d", "", markdown=False),
            Column("d_low", "", markdown=False),
            Column("d_high", "", markdown=False),
            Column("d_text", "- ours (points) [95% CI]", csv=False),
            Column("paper", "paper (Mixamo, other data)"),
        ],
        rows,
    )


# --------------------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------------------


def figures(
    preset: str | None = None,
    directory: Path = RESULTS,
    config: PaperTablesConfig | None = None,
    checkpoints: dict[str, Path] | None = None,
) -> list[Path]:
    """PNG figures of the tables: per-character ours against skinning transfer, Tab. 1 per family,
    and Tab. 4 with its intervals. Returns the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    config = paper_config(preset, config)
    directory.mkdir(parents=True, exist_ok=True)
    out = []
    keys = tuple(dict.fromkeys(TAB1_ROWS + TAB4_ROWS))
    res = {s: pose_results(config, s, keys, checkpoints) for s in PAPER_SETS}

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.6))
    for ax, (s, r) in zip(axes, res.items()):
        a = np.array([c.pmd_cm for c in r["skinning"].per_character])
        b = np.array([c.pmd_cm for c in r["ours"].per_character])
        fams = [c.family for c in r["ours"].per_character]
        for f in dict.fromkeys(fams):
            m = np.array([x == f for x in fams])
            ax.scatter(a[m], b[m], label=f, s=28)
        top = 1.05 * max(a.max(), b.max())
        ax.plot([0, top], [0, top], "k--", lw=0.8)
        ax.set(xlim=(0, top), ylim=(0, top), xlabel="skinning transfer PMD (cm)", ylabel="ours PMD (cm)",
               title=f"{s}: {int((b < a).sum())}/{len(a)} characters below the diagonal")  # fmt: skip
        ax.legend(fontsize=7)
    fig.tight_layout()
    out.append(directory / "fig_ours_vs_skinning.png")
    fig.savefig(out[-1], dpi=110)
    plt.close(fig)

    r = res["stylized-test"]
    fams = list(r["ours"].family_means())
    fig, ax = plt.subplots(figsize=(11, 4))
    width = 0.8 / len(TAB1_ROWS)
    for i, k in enumerate(TAB1_ROWS):
        fm = r[k].family_means()
        ax.bar(
            np.arange(len(fams)) + i * width,
            [fm[f][0] for f in fams],
            width,
            label=POSE_ROWS[k].label.replace("**", ""),
        )
    ax.set(xticks=np.arange(len(fams)) + 0.4 - width / 2, xticklabels=fams, ylabel="PMD (cm, 1 m tall)",
           yscale="log", title="Tab. 1 on stylized-test per family")  # fmt: skip
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    out.append(directory / "fig_tab1_families.png")
    fig.savefig(out[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, metric, name in ((axes[0], "pmd_cm", "PMD (cm)"), (axes[1], "els", "ELS")):
        for j, s in enumerate(PAPER_SETS):
            for i, k in enumerate(TAB4_ROWS):
                iv = _interval([getattr(c, metric) for c in res[s][k].per_character], config)
                ax.errorbar(j + 0.25 * (i - 1), iv.mean, yerr=[[iv.mean - iv.low], [iv.high - iv.mean]], fmt="o",
                            capsize=4, color=f"C{i}", label=POSE_ROWS[k].label.replace("**", "") if j == 0 else None)  # fmt: skip
        ax.set(
            xticks=range(len(PAPER_SETS)),
            xticklabels=list(PAPER_SETS),
            ylabel=name,
            title=f"Tab. 4: {name} (mean, 95 % interval)",
        )
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    out.append(directory / "fig_tab4_ablation.png")
    fig.savefig(out[-1], dpi=110)
    plt.close(fig)
    return out
