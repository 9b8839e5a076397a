"""data_gen.real and zptlib.evaluation.real_eval: the real-character suite, built from the committed assets."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from data_gen import real
from zptlib.io.gltf_rig import read_rig
from zptlib.io.rig_parts import coarse_labels, coincident_bones
from zptlib.core.skeleton import HUMAN


def test_sources_are_recorded_and_committed_files_match():
    sources = real.load_sources()
    assert sources, "data_gen/real_assets/sources.json lists the suite"
    for e in sources:
        for key in ("id", "licence", "author", "repo", "commit", "path", "sha256", "class"):
            assert e.get(key), f"{e.get('id')}: {key} missing"
        assert e["class"] in real.CLASSES
        assert len(e["commit"]) == 40
        if e.get("committed"):
            p = real.ASSET_DIR / e["file"]
            assert hashlib.sha256(p.read_bytes()).hexdigest() == e["sha256"], e["id"]
    attribution = (real.ASSET_DIR / "ATTRIBUTION.md").read_text()
    assert all(e["id"] in attribution for e in sources)
    # Reserved for an independent check: never in the suite.
    for e in sources:
        text = " ".join(str(e.get(k, "")) for k in ("author", "repo", "path", "notes")).lower()
        assert "quaternius" not in e.get("author", "").lower() and "kaykit" not in text
        assert not (e["repo"] == "mrdoob/three.js") and "fox.glb" != e["path"].lower().rsplit("/", 1)[-1]


def test_splits_are_disjoint_and_cover_every_class():
    sources = real.load_sources()
    split = real.split_of(sources)
    usable = [e for e in sources if real.usable(e)]
    assert set(split) == {e["id"] for e in usable}
    for cls in ("stylized", "creature", "quadruped"):
        ids = [e["id"] for e in usable if e["class"] == cls and e.get("split") is None]
        assert {split[i] for i in ids} == {"val", "test"}, cls
    assert all(e["kind"] != "animations" for e in usable)


def test_explicit_split_records_leave_val_and_test_alone():
    """A record with ``"split": "train"`` is in real-train only, and listing it moves no other character."""
    sources = real.load_sources()
    split = real.split_of(sources)
    train = {e["id"] for e in sources if e.get("split") == "train" and real.usable(e)}
    assert train and {i for i, s in split.items() if s == "train"} == train
    assert set(real.split_of([e for e in sources if e.get("split") is None]).items()) <= set(split.items())
    assert all(e.get("split") in (None, *real.EXPLICIT_SPLITS) for e in sources)


def test_build_character_from_own_clip():
    sources = {e["id"]: e for e in real.load_sources()}
    entry = sources["khronos_rigged_figure"]
    arrays = real.build_character(entry, "test", sources, n_frames=4)
    assert arrays is not None
    rig = read_rig(real.asset_file(entry))
    np.testing.assert_allclose(arrays["rest"], rig.vertices, atol=1e-5)
    posed = arrays["posed"]
    assert posed.shape == (4, len(rig.vertices), 3) and np.isfinite(posed).all()
    h = float(arrays["height"])
    # Every chosen frame is away from the rest and from the others.
    d_rest = np.linalg.norm(posed - arrays["rest"][None], axis=-1).max(axis=1) / h
    assert (d_rest > real.NEAR_REST).all()
    assert len({tuple(np.round(p[:5].ravel(), 4)) for p in posed}) == 4
    names = list(arrays["source_names"])
    assert "pelvis" in names and len(names) == len(set(names))
    assert arrays["source_joints"].shape == (4, len(names), 3)
    # Root translation removed: the pelvis stays where it rests.
    k = names.index("pelvis")
    np.testing.assert_allclose(
        arrays["source_joints"][:, k], arrays["source_rest_joints"][None, k].repeat(4, 0), atol=1e-5
    )
    c, _ = coarse_labels(arrays["labels"].astype(np.int64), HUMAN)
    assert len(np.unique(c)) >= 8  # head, torso, arms and legs all present
    # The rig's own turns: proper rotations that carry the arm's bone from its rest to its pose.
    r = arrays["source_rotations"].astype(np.float64)
    rot_names = list(arrays["source_rotation_names"])
    assert set(names) <= set(rot_names) and r.shape == (4, len(rot_names), 3, 3)
    assert np.allclose(np.linalg.det(r), 1.0, atol=1e-4)


def test_choose_frames_farthest_first():
    rest = np.zeros((2, 3))
    joints = np.array([[[0, 0, 0], [0.001, 0, 0]], [[0, 0, 0], [0.5, 0, 0]], [[0, 0, 0], [0.2, 0, 0]]])
    idx = real.choose_frames(joints, rest, 5, height=1.0)
    assert idx.tolist()[0] == 1 and 0 not in idx.tolist()  # the near-rest frame is never chosen


def test_missing_optional_asset_is_skipped(tmp_path, monkeypatch):
    monkeypatch.setenv(real.ASSETS_ENV, str(tmp_path))
    entry = {
        "id": "nowhere",
        "file": None,
        "path": "x/nowhere.glb",
        "repo": "",
        "commit": "",
        "class": "stylized",
    }
    assert real.asset_file(entry) is None
    assert real.build_character(entry, "val", {}, 3) is None


@pytest.mark.parametrize("split", ["val", "test"])
@pytest.mark.slow
def test_real_sets_build(split, tmp_path):
    counts = real.build_real_set(tmp_path, "fast", 0, split)
    assert counts["characters"] >= 10
    assert counts["per_class"]["stylized"] >= 4 and counts["per_class"]["quadruped"] >= 3


@pytest.mark.slow
def test_real_train_builds_from_its_committed_assets(tmp_path):
    """real-train: every committed train character builds (its humanoids without clips posed by the
    kit's training motions), and none of real-val or real-test is in it."""
    sources = real.load_sources()
    split = real.split_of(sources)
    committed = {e["id"] for e in sources if split.get(e["id"]) == "train" and e.get("committed")}
    counts = real.build_real_set(tmp_path, "fast", 9200, "train")
    built = {p.stem for p in tmp_path.glob("*.npz")}
    assert committed <= built and all(split[i] == "train" for i in built)
    assert counts["characters"] == len(built) >= 5


@pytest.mark.slow
def test_real_val_frames_and_body_plans(tmp_path, monkeypatch):
    """(U) on real-val: every humanoid, quadruped and two-legged creature's frame found from its arrays
    and from its file, no humanoid refused, every creature without a skeleton of its own (the robots)
    refused by the biped check, the creatures with one ((W): birds) taken by the creature path."""
    from zptlib.evaluation import real_eval

    (tmp_path / "real-val").mkdir()
    real.build_real_set(tmp_path / "real-val", "fast", 0, "val")
    monkeypatch.setattr(real_eval, "set_dir", lambda name, preset=None: tmp_path / name)
    res = real_eval.frame_accuracy(real_eval.load_real_set("val"))
    assert {r["skeleton"] for r in res if r["class"] == "creature"} == {"human", "creature"}
    # From the arrays alone the eagle's frame is found; the seagull, wings spread wide, is read as a
    # biped tilted 25 degrees (docs/creatures_body_plan.md): a known miss, its file's frame is right.
    assert {r["id"] for r in res if r["skeleton"] == "creature" and r["arrays right"]} == {"m2m_bird_eagle"}
    for r in res:
        assert r["file right"], r
        if r["class"] != "creature":
            assert r["arrays right"], r
        if r["class"] in ("realistic", "stylized"):
            assert r["biped problems"] == [], r
        elif r["skeleton"] == "creature":
            assert r["biped problems"] is None, r  # the creature path, no biped check
        elif r["class"] == "creature":
            assert r["biped problems"], r


def test_coincident_bones_leave_one_out():
    # A torso bone on the hips and a fake shoulder on the upper arm: the pelvis and the arm stay.
    joint_of = ("spine_lower", "pelvis", "clavicle.L", "upperarm.L", None)
    rest = np.array([[0, 1, 0], [0, 1, 0], [0.2, 1.5, 0], [0.2, 1.5, 0], [0, 1, 0]], dtype=float)
    drop = coincident_bones(joint_of, rest, height=1.8)
    assert drop.tolist() == [True, False, True, False, False]


@pytest.mark.parametrize("up, forward", [("+y", "+z"), ("+y", "-z"), ("+y", "+x"), ("+z", "-y")])
def test_frame_rotation_maps_the_file_axes_to_canonical(up, forward):
    r = real.frame_rotation(up, forward)
    assert np.allclose(r @ r.T, np.eye(3)) and np.isclose(np.linalg.det(r), 1.0)
    ax = {"x": 0, "y": 1, "z": 2}
    u = np.zeros(3)
    u[ax[up[1]]] = 1.0 if up[0] == "+" else -1.0
    f = np.zeros(3)
    f[ax[forward[1]]] = 1.0 if forward[0] == "+" else -1.0
    assert np.allclose(r @ u, [0, 1, 0]) and np.allclose(r @ f, [0, 0, 1])
    if (up, forward) == ("+y", "+z"):
        assert np.allclose(r, np.eye(3))
