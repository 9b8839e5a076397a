"""zptlib.evaluation.quadruped_tables: Tab. 3 on a tiny synthetic case (the average quadruped and a short-legged
copy), the evaluation poses, the rows' spread and paired gaps, and the learned rows' plumbing on a
tiny quadruped module."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from zptlib.evaluation import quadruped_tables as T3
from zptlib.core.character import Character
from zptlib.evaluation.metrics import bootstrap_mean
from zptlib.core.pose import pose_character
from zptlib.core.quadruped import CLIPS, QuadrupedPoses, average_quadruped, quadruped_test_poses


def _short_legged(scale_y: float = 0.6) -> Character:
    """The average quadruped squashed vertically about the floor: a stand-in hippo (same body length)."""
    a = average_quadruped()
    s = np.array([1.0, scale_y, 1.0], np.float32)
    return Character(
        a.vertices * s, a.faces, a.weights, a.joints * s, name=f"squat-{scale_y}", skeleton=a.skeleton
    )


@pytest.fixture(scope="module")
def animals():
    return [average_quadruped(), _short_legged(0.6), _short_legged(0.8)]


@pytest.fixture(scope="module")
def poses():
    return T3.evaluation_poses(1, 1)


def test_evaluation_poses_are_fixed_clip_frames_and_sampled_poses():
    p = T3.evaluation_poses(3, 2)
    assert len(p) == 3 * len(CLIPS) + 2
    assert list(p.source) == [c for c in CLIPS for _ in range(3)] + ["sampled", "sampled"]
    t = quadruped_test_poses()
    walk = int((t.source == "walk").sum())
    np.testing.assert_array_equal(p.frame[:3], [walk // 6, walk // 2, (5 * walk) // 6])
    again = T3.evaluation_poses(3, 2)
    np.testing.assert_array_equal(p.poses, again.poses)  # deterministic
    # Every pose is one of the committed test poses, none twice.
    keys = {tuple(x.round(6).ravel()) for x in t.poses}
    assert all(tuple(x.round(6).ravel()) in keys for x in p.poses)
    assert len({tuple(x.round(6).ravel()) for x in p.poses}) == len(p)
    with pytest.raises(ValueError, match="fewer than frames_per_clip"):
        T3.evaluation_poses(1000)
    with pytest.raises(ValueError, match="frames_per_clip must be >= 1"):
        T3.Tab3Config(frames_per_clip=0)


def test_do_nothing_is_the_rest_pose_error_slow_reference(animals, poses):
    ev = T3.evaluate_quadrupeds(animals, poses, config=T3.QuadrupedEvalConfig(methods=("nothing",)))
    for ch, r in zip(animals, ev.results["nothing"]):
        with torch.no_grad():
            gt = pose_character(ch, poses.poses).vertices.numpy().astype(np.float64)
        # Slow obvious reference: vertex by vertex, in cm of the 1 m body length.
        per_pose = []
        for k in range(len(poses)):
            d = [np.sqrt(((gt[k, v] - ch.vertices[v]) ** 2).sum()) for v in range(ch.num_vertices)]
            per_pose.append(100.0 * np.mean(d) / r.body_length)
        np.testing.assert_allclose(r.per_pose_pmd_cm, per_pose, rtol=1e-5)
        assert r.pmd_cm == pytest.approx(np.mean(per_pose), rel=1e-5) and r.pmd_cm > 1.0
        assert 0.0 < r.els <= 1.0
    # The squashed copies keep the body length: the normalisation is the length, not the height.
    assert ev.results["nothing"][1].body_length == pytest.approx(
        ev.results["nothing"][0].body_length, rel=1e-6
    )


def test_identity_pose_gives_pmd_zero_and_els_one(animals):
    rest = QuadrupedPoses(np.zeros((2, 24, 3), np.float32), np.array(["sampled"] * 2), -np.ones(2, np.int64))
    ev = T3.evaluate_quadrupeds(
        animals[:2], rest, config=T3.QuadrupedEvalConfig(methods=("nothing", "skinning"))
    )
    for m in ("nothing", "skinning"):
        for r in ev.results[m]:
            assert r.pmd_cm == pytest.approx(0.0, abs=1e-4) and r.els == pytest.approx(1.0, abs=1e-5)


def test_rows_carry_spread_intervals_and_paired_gaps(animals, poses):
    ev = T3.evaluate_quadrupeds(
        animals, poses, config=T3.QuadrupedEvalConfig(methods=("nothing", "skinning"))
    )
    # A stand-in "ours": half the rest-pose error on every animal (the rows' arithmetic, not a method).
    ev.results["ours"] = [
        T3.HippoResult(r.name, "ours", r.pmd_cm / 2, min(1.0, r.els + 0.01), r.per_pose_pmd_cm / 2, r.per_pose_els)
        for r in ev.results["nothing"]
    ]  # fmt: skip
    rows = {r["method_key"]: r for r in T3.tab3_rows(ev, resamples=500, seed=1)}
    assert list(rows) == ["nothing", "skinning", "ours"]
    for r in rows.values():
        assert r["pmd_low"] <= r["pmd_cm"] <= r["pmd_high"] and r["els_low"] <= r["els"] <= r["els_high"]
        assert r["characters"] == 3 and r["pairs"] == 3 * len(poses)
    nothing = ev.values("nothing")
    assert rows["nothing"]["pmd_cm"] == pytest.approx(nothing.mean())
    assert rows["nothing"]["pmd_sd"] == pytest.approx(nothing.std())
    iv = bootstrap_mean(nothing - ev.values("ours"), resamples=500, seed=1)
    assert rows["nothing"]["d_pmd"] == pytest.approx(nothing.mean() / 2)
    assert (rows["nothing"]["d_pmd_low"], rows["nothing"]["d_pmd_high"]) == pytest.approx((iv.low, iv.high))
    assert "d_pmd" not in rows["ours"] and rows["ours"]["paper"] == "ZPT 8.28 / 0.86"
    # Without "ours" there is no gap column to fill.
    del ev.results["ours"]
    assert all("d_pmd" not in r for r in T3.tab3_rows(ev, resamples=50))


def test_bad_input_is_refused(animals, poses):
    with pytest.raises(ValueError, match="unknown methods"):
        T3.QuadrupedEvalConfig(methods=("spt",))
    for kw in (dict(ttt_batch=0), dict(ttt_iterations=-1), dict(pose_iterations=-1)):
        with pytest.raises(ValueError, match=f"{next(iter(kw))} must be >= "):
            T3.QuadrupedEvalConfig(**kw)
    assert T3.QuadrupedEvalConfig(methods=["nothing"]).methods == ("nothing",)
    with pytest.raises(ValueError, match="'part_level' needs part_model"):
        T3.evaluate_quadrupeds(animals, poses, config=T3.QuadrupedEvalConfig(methods=("part_level",)))
    with pytest.raises(ValueError, match="need pose_model and shape_model"):
        T3.evaluate_quadrupeds(animals, poses, config=T3.QuadrupedEvalConfig(methods=("ours",)))
    from tests.pose_helpers import box_character

    with pytest.raises(ValueError, match="not on the quadruped skeleton"):
        T3.evaluate_quadrupeds([box_character()], poses, config=T3.QuadrupedEvalConfig(methods=("nothing",)))
    bad = QuadrupedPoses(np.zeros((1, 21, 3), np.float32), np.array(["sampled"]), -np.ones(1, np.int64))
    with pytest.raises(ValueError, match=r"poses must be \(P, 24, 3\)"):
        T3.evaluate_quadrupeds(animals, bad, config=T3.QuadrupedEvalConfig(methods=("nothing",)))


@pytest.mark.slow
def test_learned_rows_and_the_table_on_a_tiny_module(animals, monkeypatch):
    """The whole of Tab. 3 on a tiny module: every row, finite, TTT changing the result, the files."""
    from tests.tiny_quadruped_modules import tiny_pose_checkpoint
    from zptlib.models.pose_deform import load_pose_deform
    from zptlib.models.shape import load_shape_model

    path = tiny_pose_checkpoint()
    model, ck = load_pose_deform(path)
    shape = load_shape_model(ck["config"]["shape_checkpoint"])[0]
    poses = T3.evaluation_poses(1, 0).subset([0, 3])
    config = T3.QuadrupedEvalConfig(ttt_iterations=2, pose_iterations=10, keep_predictions=True)
    ev = T3.evaluate_quadrupeds(animals[:2], poses, model, shape, config=config)
    assert (
        set(ev.results) == set(T3.METHODS) - {"part_level"}
        and ev.pose_fit_cm is not None
        and ev.pose_fit_cm < 5.0
    )
    for m in ev.results:
        for r in ev.results[m]:
            assert (
                np.isfinite(r.pmd_cm)
                and 0 < r.els <= 1
                and r.predicted.shape == (2, animals[0].num_vertices, 3)
            )
    a, b = ev.results["ours_no_ttt"][0].predicted, ev.results["ours"][0].predicted
    assert np.abs(a - b).max() > 1e-7  # test-time training moved the module
    assert set(ev.parts) == {c.name for c in animals[:2]} and ev.parts[animals[0].name].max() < 17
    # The table through the reproduce stage's function, on this evaluation.
    monkeypatch.setattr(T3, "hippo_evaluation", lambda config, checkpoint=None: ev)
    table = T3.tab3("fast", config=T3.Tab3Config(preset="fast", frames_per_clip=1, sampled=0, resamples=100))
    assert table.name == "tab3_hippos" and [r["method_key"] for r in table.rows] == [
        k for k in T3.METHODS if k != "part_level"
    ]
    md = table.markdown()
    assert (
        "1 m body length" in md
        and "No part-level row" in md
        and "SPT 10.28 / 0.28" in md
        and "hippo-test" in md
        and "{" not in md
    )
    assert table.outro and all(line.startswith("- ") for line in table.outro)


def test_reproduce_lists_the_stage():
    from zptlib.evaluation import reproduce

    assert reproduce.TABLES["tab3"] is T3.tab3


def test_the_learned_transform_rows_sit_before_ours_and_are_no_method_of_one_module():
    assert set(T3.TRANSFORM_ROWS) <= set(T3.ROWS) and not set(T3.TRANSFORM_ROWS) & set(T3.METHODS)
    assert set(T3.TRANSFORM_ROWS.values()) <= set(T3.METHODS)
    assert T3.ROWS.index("transforms") < T3.ROWS.index("ours")
    with pytest.raises(ValueError, match="unknown methods"):
        T3.QuadrupedEvalConfig(methods=("transforms",))
