"""Tests of zptlib/evaluation/reproduce.py: the tables are computed from the checkpoints, not copied."""

from __future__ import annotations

import csv

import pytest
import torch

from zptlib import REPO_ROOT
from zptlib.evaluation.reproduce import shape_table


@pytest.fixture(scope="module")
def committed_rows():
    from data_gen.build import build

    for name in ("stylized-test", "clothed-test"):
        build(name, "fast", quiet=True)
    with (REPO_ROOT / "results" / "shape.csv").open() as fh:
        return {(r["set"], r["method"]): r for r in csv.DictReader(fh)}


@pytest.mark.slow
def test_committed_table_is_what_the_checkpoint_gives_and_a_perturbed_one_moves_it(tmp_path, committed_rows):
    torch.set_num_threads(1)
    method = "ZPT shape module (full)"
    ck = torch.load(REPO_ROOT / "checkpoints" / "shape.pt", weights_only=False)
    fresh = shape_table("fast", {method: REPO_ROOT / "checkpoints" / "shape.pt"}, sets=("stylized-test",))
    row = next(r for r in fresh.rows if r["method"] == method)
    ref = committed_rows[("stylized-test", method)]
    assert f"{row['iou']:.3f}" == f"{float(ref['iou']):.3f}"
    assert f"{row['part_accuracy']:.3f}" == f"{float(ref['part_accuracy']):.3f}"
    # Scramble the part head: the table must follow the checkpoint.
    g = torch.Generator().manual_seed(0)
    for k, v in ck["state_dict"].items():
        if k.startswith("decoder.part_head"):
            ck["state_dict"][k] = v + torch.randn(v.shape, generator=g) * v.std()
    torch.save(ck, tmp_path / "perturbed.pt")
    moved = shape_table("fast", {method: tmp_path / "perturbed.pt"}, sets=("stylized-test",))
    row2 = next(r for r in moved.rows if r["method"] == method)
    assert row2["iou"] == pytest.approx(row["iou"], abs=1e-9)  # the occupancy path is untouched
    assert abs(row2["part_accuracy"] - row["part_accuracy"]) > 0.02


def test_a_missing_checkpoint_is_an_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing"):
        shape_table("fast", {"x": tmp_path / "nope.pt"})


def test_family_table_follows_the_characters_families(committed_rows):
    from zptlib.io.datasets import load_character_set
    from zptlib.evaluation.reproduce import shape_families_table, shape_table

    torch.set_num_threads(1)
    method = "ZPT shape module (full)"
    ck = {method: REPO_ROOT / "checkpoints" / "shape.pt"}
    fam = shape_families_table("fast", ck)
    chars = load_character_set("stylized-test", "fast", samples=False).characters
    families = list(dict.fromkeys(c.meta["style_family"] for c in chars))
    assert [c.key for c in fam.columns] == ["method", "all", *families, "worst_family"]
    per = {r["method"]: r for r in fam.rows}
    from zptlib.evaluation.paper_tables import OURS_HEAD_ALONE, OURS_SHAPE_ALONE

    assert set(per) == {
        "nearest-point transfer (NBS-like baseline)",
        OURS_HEAD_ALONE,
        OURS_SHAPE_ALONE,
        method,
    }
    # The overall mean is the one of the main table (the same evaluation), and the worst family
    # is no better than the mean.
    main = next(r for r in shape_table("fast", ck, sets=("stylized-test",)).rows if r["method"] == method)
    assert per[method]["all"] == pytest.approx(main["part_accuracy"])
    assert per[method]["worst_family"] <= per[method]["all"] + 1e-12


@pytest.mark.slow
def test_committed_pose_table_is_what_the_checkpoint_gives_and_a_perturbed_one_moves_it(tmp_path):
    from data_gen.build import build
    from zptlib.models.pose_deform import COMMITTED_CHECKPOINT
    from zptlib.evaluation.reproduce import pose_table

    torch.set_num_threads(1)
    build("eval-pairs", "fast", quiet=True)
    with (REPO_ROOT / "results" / "pose.csv").open() as fh:
        committed = {(r["set"], r["method"]): r for r in csv.DictReader(fh)}
    path = REPO_ROOT / "checkpoints" / COMMITTED_CHECKPOINT
    fresh = {r["method"]: r for r in pose_table("fast", path, sets=("humans-test",)).rows}
    for method in ("do nothing", "skinning transfer", "ours"):
        ref = committed[("humans-test", method)]
        assert f"{fresh[method]['pmd_cm']:.2f}" == f"{float(ref['pmd_cm']):.2f}"
        assert f"{fresh[method]['els']:.3f}" == f"{float(ref['els']):.3f}"
    # Scramble the blend-weight net: "ours" must follow the checkpoint, the references must not move.
    ck = torch.load(path, weights_only=False)
    g = torch.Generator().manual_seed(0)
    for k, v in ck["state_dict"].items():
        if k.startswith("assign") and v.is_floating_point():
            ck["state_dict"][k] = v + torch.randn(v.shape, generator=g) * v.std()
    torch.save(ck, tmp_path / "perturbed.pt")
    moved = {
        r["method"]: r for r in pose_table("fast", tmp_path / "perturbed.pt", sets=("humans-test",)).rows
    }
    assert moved["do nothing"]["pmd_cm"] == pytest.approx(fresh["do nothing"]["pmd_cm"])
    assert moved["skinning transfer"]["pmd_cm"] == pytest.approx(fresh["skinning transfer"]["pmd_cm"])
    assert abs(moved["ours"]["pmd_cm"] - fresh["ours"]["pmd_cm"]) > 0.05
    with pytest.raises(FileNotFoundError, match="missing"):
        pose_table("fast", tmp_path / "nope.pt")
