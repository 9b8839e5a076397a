"""Tests of zptlib/evaluation/paper_tables.py: the paper's tables are measurements of the committed checkpoints.

The committed ``results/`` tables are the fast preset's; a fresh evaluation gives their numbers, and
a checkpoint with perturbed weights moves its own row and no other.
"""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch

from zptlib import REPO_ROOT
from zptlib.evaluation import paper_tables as pt

torch.set_num_threads(1)
FAST = pt.CONFIGS["fast"]
CHEAP = ("nothing", "skinning", "part_level", "ours_no_ttt")


@pytest.fixture(scope="module")
def committed():
    from data_gen.build import build

    for name in ("stylized-test", "eval-pairs"):
        build(name, "fast", quiet=True)
    with (REPO_ROOT / "results" / "tab1_pose_transfer.csv").open() as fh:
        return {(r["set"], r["method_key"]): r for r in csv.DictReader(fh)}


def _perturbed(tmp_path, name: str, prefix: str, seed: int = 0):
    ck = torch.load(REPO_ROOT / "checkpoints" / pt.POSE_CHECKPOINTS[name], weights_only=False)
    g = torch.Generator().manual_seed(seed)
    for k, v in ck["state_dict"].items():
        if k.startswith(prefix) and v.is_floating_point():
            ck["state_dict"][k] = v + torch.randn(v.shape, generator=g) * v.std()
    path = tmp_path / f"{name.replace(' ', '_')}_perturbed.pt"
    torch.save(ck, path)
    return path


def test_tab1_is_what_the_checkpoints_give_and_a_perturbed_one_moves_its_row_only(committed, tmp_path):
    keys = CHEAP + ("ours",)
    fresh = pt.pose_results(FAST, "stylized-test", keys)
    for k in keys:
        ref = committed[("stylized-test", k)]
        assert f"{fresh[k].pmd_cm:.2f}" == f"{float(ref['pmd_cm']):.2f}", k
        assert f"{fresh[k].els:.3f}" == f"{float(ref['els']):.3f}", k
    moved = pt.pose_results(
        FAST, "stylized-test", CHEAP, {"part-level": _perturbed(tmp_path, "part-level", "transform")}
    )
    assert abs(moved["part_level"].pmd_cm - fresh["part_level"].pmd_cm) > 0.1
    for k in ("nothing", "skinning", "ours_no_ttt"):
        assert moved[k].pmd_cm == pytest.approx(fresh[k].pmd_cm, rel=1e-9), k
    ours = pt.pose_results(FAST, "stylized-test", ("ours_no_ttt", "part_level"),
                           {"ours": _perturbed(tmp_path, "ours", "assign")})  # fmt: skip
    assert abs(ours["ours_no_ttt"].pmd_cm - fresh["ours_no_ttt"].pmd_cm) > 0.1
    assert ours["part_level"].pmd_cm == pytest.approx(fresh["part_level"].pmd_cm, rel=1e-9)
    with pytest.raises(FileNotFoundError, match="missing"):
        pt.pose_results(FAST, "stylized-test", ("part_level",), {"part-level": tmp_path / "nope.pt"})


def test_tab1_rows_carry_their_spread_and_the_paired_gap(committed):
    table = pt.tab1(sets=("stylized-test",), config=FAST)
    rows = {r["method_key"]: r for r in table.rows}
    assert list(rows) == list(pt.TAB1_ROWS)
    res = pt.pose_results(FAST, "stylized-test", pt.TAB1_ROWS)
    ours = np.array([c.pmd_cm for c in res["ours"].per_character])
    for k, r in rows.items():
        per = np.array([c.pmd_cm for c in res[k].per_character])
        assert r["pmd_cm"] == pytest.approx(per.mean()) and r["pmd_sd"] == pytest.approx(per.std())
        assert r["pmd_low"] <= r["pmd_cm"] <= r["pmd_high"]
        if k != "ours":
            assert r["d_pmd"] == pytest.approx((per - ours).mean())
            assert r["d_pmd_low"] <= r["d_pmd"] <= r["d_pmd_high"]
        assert r["pairs"] == r["characters"] * 6 * FAST.frames_per_motion  # 6 motions in the fast set
    assert "d_pmd" not in rows["ours"]
    assert rows["ours"]["paper"].startswith("ZPT") and rows["nothing"]["paper"] is None
    md = table.markdown()
    assert "95% CI" in md and "pmd_low" not in md and "pmd_low" in table.csv().splitlines()[0]
    assert any(line.startswith("- stylized-test, PMD") for line in table.outro)


def _row(key, d, low, high, metric="pmd"):
    return {"set": "stylized-test", "method_key": key, "method": key, f"d_{metric}": d, f"d_{metric}_low": low,
            f"d_{metric}_high": high, "d_els" if metric == "pmd" else "d_pmd": 0.0}  # fmt: skip


def test_ordering_reports_what_the_numbers_say():
    def rows(gaps):
        out = []
        for k, (d, lo, hi) in gaps.items():
            r = _row(k, d, lo, hi)
            r.update(d_els=-d, d_els_low=-hi, d_els_high=-lo)  # ELS: higher is better
            out.append(r)
        return out

    best = pt.ordering(rows({"a": (1.0, 0.5, 1.5), "b": (0.3, 0.1, 0.6)}), alternatives=("a", "b"))
    assert best[0].endswith("every gap outside its spread.") and len(best) == 2
    close = pt.ordering(rows({"a": (1.0, 0.5, 1.5), "b": (0.3, -0.1, 0.6)}), alternatives=("a", "b"))
    assert "not outside the spread" in close[0] and "b +0.30" in close[0] and "a +" not in close[0]
    behind = pt.ordering(rows({"a": (-0.4, -0.6, -0.2)}), alternatives=("a",))
    assert "ours is not best" in behind[0] and "a -0.40" in behind[0]


def test_tab2_has_the_paper_recipe_rows_and_the_gap_to_ours():
    from data_gen.build import build

    build("stylized-test", "fast", quiet=True)
    table = pt.tab2(sets=("stylized-test",), config=FAST)
    methods = [r["method"] for r in table.rows]
    assert methods == [
        pt.NEAREST_POINT, *list(pt.SHAPE_MODELS)[:-1], pt.OURS_HEAD_ALONE, pt.OURS_SHAPE_ALONE, pt.OURS_SHAPE
    ]  # fmt: skip
    ours = table.rows[-1]
    # Per character: a human-like one takes the nearest-point parts with or without the fusion;
    # any other keeps P's labels in the shape module alone, and the fused ones in ours.
    from zptlib.io.datasets import load_character_set
    from zptlib.fitting.part_registration import PartRegistrationConfig, human_like_distance

    limit = PartRegistrationConfig().human_like_distance
    chars = load_character_set("stylized-test", "fast", samples=False).characters
    (row,) = [
        r for r in pt.shape_rows("fast", None, ("stylized-test",), FAST.seed) if r.method == pt.OURS_SHAPE
    ]
    for c, e in zip(chars, row.evaluations):
        if human_like_distance(c.vertices) <= limit:
            assert e.part_accuracy == e.shape_part_accuracy
        else:
            assert e.shape_part_accuracy == e.head_part_accuracy
    assert any(e.part_accuracy != e.shape_part_accuracy for e in row.evaluations)  # the fusion moves labels
    assert "d" not in ours and ours["paper"] == "ZPT 86.9%"
    for r in table.rows[:-1]:
        assert r["d_low"] <= r["d"] <= r["d_high"] and r["low"] <= r["part_accuracy"] <= r["high"]


def test_tab4_volume_ablation_of_module_e_runs_the_same_ttt_with_the_volume_term_off(monkeypatch):
    """Tab. 4's w/o-L_v rows (ours and module (e)) differ from their with-L_v rows only in the
    volume term, and that is the config which reaches test-time training along the row's path
    (stopped at ``prepare``: no TTT is run)."""
    import dataclasses
    from types import SimpleNamespace

    from zptlib.evaluation import evaluate
    from zptlib.fitting import ttt

    assert pt.TAB4_TRANSFORM_NET_ROWS == ("transform_net_wo_v", "transform_net_ttt")
    assert pt.VOLUME_PAIRS == {"wo_v": "ours", "transform_net_wo_v": "transform_net_ttt"}
    for wo, with_v in pt.VOLUME_PAIRS.items():
        a, b = pt.POSE_ROWS[wo], pt.POSE_ROWS[with_v]
        assert (a.checkpoint, a.rotations) == (b.checkpoint, b.rotations)
        off, on = pt.row_ttt_config(wo), pt.row_ttt_config(with_v)
        assert not (off.use_volume and off.w_volume > 0) and on.use_volume and on.w_volume > 0
        assert dataclasses.replace(off, use_volume=True) == on == ttt.TTTConfig()  # nothing else changed
    assert pt.POSE_ROWS["transform_net_wo_v"].checkpoint == pt.POSE_ROWS["transform_net"].checkpoint
    assert pt.POSE_CHECKPOINTS["transform net"] == "pose_transforms.pt"
    assert pt.row_ttt_config("transform_net") is None  # Tab. 1's (e) has no TTT

    class Stop(Exception):
        pass

    seen = {}

    def prepare(model, *args, config, **kwargs):
        seen["kinematic"], seen["config"] = model.config.kinematic, config
        raise Stop

    pairs = pt._pairs("stylized-test", "fast")
    M, F = pairs.frame_index.shape
    stub = SimpleNamespace(code=torch.zeros(1), local=None)
    monkeypatch.setattr(ttt, "prepare", prepare)
    monkeypatch.setattr(pt, "_shape_row", lambda *a: SimpleNamespace(evaluations=[]))
    monkeypatch.setattr(pt, "_source_fit", lambda *a: stub)
    monkeypatch.setattr(pt, "pose_codes", lambda *a: SimpleNamespace(
        codes=np.zeros((M * F, 32), np.float32), measured_poses=np.zeros(pairs.poses.shape, np.float32)))  # fmt: skip
    monkeypatch.setattr(evaluate, "fit_shape_code", lambda *a, **k: stub)
    monkeypatch.setattr(evaluate, "predict_parts", lambda *a, **k: SimpleNamespace(labels=None))
    for key in ("transform_net_wo_v", "transform_net_ttt", "wo_v"):
        spec = pt.POSE_ROWS[key]
        path = (pt.CHECKPOINTS / pt.POSE_CHECKPOINTS[spec.checkpoint]).resolve()
        with pytest.raises(Stop):
            pt._evaluate.__wrapped__(FAST, "stylized-test", str(path), spec.method, spec.rotations)
        assert seen.pop("config") == pt.row_ttt_config(key), key
        # ours is the kinematic module, (e) the learned-transform one
        assert seen.pop("kinematic") == (spec.checkpoint == "ours"), key


def test_committed_tab4_has_module_e_with_and_without_the_volume_term():
    with (REPO_ROOT / "results" / "tab4_ablation.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    keys = list(pt.TAB4_ROWS + pt.TAB4_TRANSFORM_NET_ROWS)
    for s in pt.PAPER_SETS:
        d = {r["method_key"]: r for r in rows if r["set"] == s}
        assert list(d) == keys
        for wo, with_v in pt.VOLUME_PAIRS.items():
            a, b = d[wo], d[with_v]
            assert a["characters"] == b["characters"] and a["pairs"] == b["pairs"]
            for m, col in (("pmd", "pmd_cm"), ("els", "els")):
                # the paired gap over the same characters is the gap of the means
                assert float(a[f"d_{m}_lv"]) == pytest.approx(float(a[col]) - float(b[col]), abs=1e-9)
                assert float(a[f"d_{m}_lv_low"]) <= float(a[f"d_{m}_lv"]) <= float(a[f"d_{m}_lv_high"])
        assert float(d["wo_v"]["d_pmd_lv"]) == pytest.approx(float(d["wo_v"]["d_pmd"]))  # its pair is ours
        assert d["transform_net_wo_v"]["pmd_cm"] != d["transform_net_ttt"]["pmd_cm"]  # L_v moves (e)
        assert d["transform_net_ttt"]["paper"] == "" and d["ours"]["paper"].startswith("ZPT")
