"""Tests of data_gen/eval_pairs.py (writing) and the evaluation-pair reader of zptlib/io/datasets.py, on
small stand-in characters and on the real fast set."""

from __future__ import annotations

import numpy as np
import pytest

from data_gen import eval_pairs as E
from data_gen import motions as M
from zptlib.io import datasets
from zptlib.core import skeleton
from zptlib.core.pose import pose_character


@pytest.fixture(scope="module")
def stand_ins():
    from data_gen.humans import sample_humans

    return sample_humans(2, seed=77)


@pytest.fixture(scope="module")
def selection():
    clips = [M.test_motion(n) for n in ("walk", "jump", "wave")]
    return E.make_selection(clips, ("walk", "jump", "wave"), 3)


def _write(d, stand_ins, selection, budget=E.STORE_BUDGET_BYTES, seed=0):
    E.write_source(d, selection, stand_ins[0])
    return E.write_eval_set(d, "stand-in", stand_ins, selection, seed=seed, budget_bytes=budget)


def test_selection():
    assert list(E.select_frames(40, 4)) == [5, 15, 24, 34]
    assert len(E.select_motions(0)) == 28 and E.select_motions(6)[0] == "walk"
    assert set(E.EVAL_MOTION_ORDER) == set(M.TEST_MOTIONS)
    with pytest.raises(ValueError):
        E.select_motions(29)
    with pytest.raises(ValueError):
        E.select_frames(40, 0)
    with pytest.raises(ValueError):
        E.make_selection([M.test_motion("walk")], ("walk", "run"), 2)


def test_shapes_and_ground_truth_is_lbs_of_the_stored_pose(tmp_path, stand_ins, selection):
    counts = _write(tmp_path, stand_ins, selection)
    assert counts == {"characters": 2, "pairs": 18, "gt_stored": True,
                      "gt_bytes": sum(9 * c.num_vertices * 12 for c in stand_ins)}  # fmt: skip
    ep = datasets.read_eval_pairs(tmp_path, "stand-in")
    assert ep.gt_stored and len(ep) == 18 and ep.character_names == [c.name for c in stand_ins]
    assert ep.poses.shape == (3, 3, skeleton.HUMAN.num_joints, 3) and ep.transl.shape == (3, 3, 3)
    assert ep.source_vertices.shape == (3, 3, ep.source.num_vertices, 3)
    walk = M.test_motion("walk")
    np.testing.assert_array_equal(ep.poses[0], walk.poses[ep.frame_index[0]])
    np.testing.assert_array_equal(ep.transl[0], walk.transl[ep.frame_index[0]])
    items = list(ep)
    assert len(items) == 18
    for it in items[::5]:
        c = ep.characters[it.character_index]
        assert it.gt_vertices.shape == (c.num_vertices, 3) and it.gt_vertices.dtype == np.float32
        want = pose_character(c, it.pose[None]).vertices[0].numpy()
        np.testing.assert_allclose(it.gt_vertices, want, atol=1e-6)
        src = pose_character(ep.source, it.pose[None]).vertices[0].numpy()
        np.testing.assert_allclose(it.source_vertices, src, atol=1e-6)
        assert it.pose is not None and it.frame == ep.frame_index[it.motion_index, it.slot]
    # Identity: character 0 is the source stand-in, so its ground truth is the posed source.
    np.testing.assert_allclose(ep.gt_vertices(0), ep.source_vertices, atol=1e-5)
    # A pose actually moves the mesh.
    assert np.abs(ep.gt_vertices(1)[1, 1] - ep.characters[1].vertices).max() > 0.1


def test_regenerated_ground_truth_matches_stored(tmp_path, stand_ins, selection):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    assert _write(a, stand_ins, selection)["gt_stored"]
    assert not _write(b, stand_ins, selection, budget=1000)["gt_stored"]
    ea, eb = datasets.read_eval_pairs(a, "stand-in"), datasets.read_eval_pairs(b, "stand-in")
    assert not eb.gt_stored
    for c in range(2):
        np.testing.assert_allclose(eb.gt_vertices(c), ea.gt_vertices(c), atol=1e-6)
    # A tampered check is caught.
    eb.gt_check[1] += 0.01
    eb._gt.clear()
    with pytest.raises(ValueError, match="rebuild"):
        eb.gt_vertices(1)


def test_same_seed_same_pairs(tmp_path, stand_ins, selection):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    _write(a, stand_ins, selection, seed=3)
    _write(b, stand_ins, selection, seed=3)
    with np.load(a / "stand-in.npz") as za, np.load(b / "stand-in.npz") as zb:
        assert za.files == zb.files
        for k in za.files:
            np.testing.assert_array_equal(za[k], zb[k])


def test_bad_input(tmp_path, selection):
    with pytest.raises(ValueError):
        E.write_eval_set(tmp_path, "empty", [], selection, seed=0)
    with pytest.raises(FileNotFoundError):
        datasets.read_eval_pairs(tmp_path, "nothing")
    with pytest.raises(ValueError):
        datasets.load_eval_pairs("humans")


def test_real_fast_set():
    from data_gen.build import build
    from zptlib.core.presets import data_preset

    build("eval-pairs", "fast", quiet=True)
    cfg = data_preset("fast")
    for name in datasets.TEST_SETS:
        ep = datasets.load_eval_pairs(name, "fast")
        assert ep.frame_index.shape == (cfg.eval_motions, cfg.eval_frames_per_motion)
        assert ep.num_characters == (cfg.n_stylized_test if name == "stylized-test" else cfg.n_clothed_test)
        it = next(iter(ep))
        want = pose_character(ep.characters[0], it.pose[None]).vertices[0].numpy()
        np.testing.assert_allclose(it.gt_vertices, want, atol=1e-6)
