"""Hard-surface characters (robots / mechs, blocky mannequins): valid closed pieces on the rig,
rigid or ball-blended skinning, canonical frame, drawn height, determinism, train/test ranges."""

import time

import numpy as np
import pytest
import torch

from data_gen import hardsurface as H
from zptlib.core.character import Character
from zptlib.evaluation.metrics import els
from zptlib.core.pose import pose_character, sample_poses
from zptlib.core.skeleton import HUMAN

J = HUMAN.joint_index
CASES = [(fam, split) for fam in H.FAMILIES for split in H.SPLITS]


@pytest.fixture(scope="module")
def made():
    """Three characters per family and split (the seeds pick a mech, claws and a mono-eye head)."""
    torch.set_num_threads(1)
    return {(fam, split): H.sample_hardsurface(fam, 3, 5, split) for fam, split in CASES}


def _pieces(c: Character):
    """(record, local faces) of every piece of a character."""
    for r in c.meta["pieces"]:
        s, e = r["start"], r["stop"]
        f = c.faces[(c.faces[:, 0] >= s) & (c.faces[:, 0] < e)]
        yield r, f - s


def _closed_outward(v: np.ndarray, f: np.ndarray) -> bool:
    # Closed and consistently oriented: every directed edge once, its reverse present; outward:
    # positive signed volume.
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    key = e[:, 0] * (len(v) + 1) + e[:, 1]
    rev = e[:, 1] * (len(v) + 1) + e[:, 0]
    if len(np.unique(key)) != len(key) or not np.isin(rev, key).all():
        return False
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return np.einsum("ij,ij->i", a, np.cross(b, c)).sum() > 0


def test_valid_characters(made):
    for (fam, split), chars in made.items():
        for c in chars:
            assert isinstance(c, Character)
            assert 300 <= len(c.faces) <= 20_000, (c.name, len(c.faces))
            assert np.isfinite(c.vertices).all() and np.isfinite(c.joints).all()
            assert c.faces.min() >= 0 and c.faces.max() < c.num_vertices
            assert len(np.unique(c.faces)) == c.num_vertices  # no unreferenced vertex
            assert np.all(c.weights >= 0)
            np.testing.assert_allclose(c.weights.sum(1), 1.0, atol=1e-5)
            assert c.meta["family"] == fam and c.meta["split"] == split
            assert c.meta["params"]["seed"] == c.meta["seed"]
            # Pieces tile the vertex array, each a closed outward shell, one component each.
            recs = c.meta["pieces"]
            assert recs[0]["start"] == 0 and recs[-1]["stop"] == c.num_vertices
            assert all(a["stop"] == b["start"] for a, b in zip(recs[:-1], recs[1:]))
            n_faces = 0
            for r, f in _pieces(c):
                n_faces += len(f)
                assert _closed_outward(c.vertices[r["start"] : r["stop"]].astype(np.float64), f), r["name"]
            assert n_faces == len(c.faces)
            assert c.meta["components"] == len(recs)


def test_every_part_label_appears(made):
    for chars in made.values():
        for c in chars:
            assert set(np.unique(c.part_labels())) == set(range(HUMAN.num_parts)), c.name


def test_same_seed_same_character_in_any_order(made):
    c = made[("robot", "test")][2]
    again = H.make_robot(5 * 100_000 + 2, "test")  # built alone, not third in a batch
    for k in ("vertices", "faces", "weights", "joints"):
        np.testing.assert_array_equal(getattr(c, k), getattr(again, k))
    m = H.sample_mannequins(2, 9, "train")[::-1]
    assert np.array_equal(m[1].vertices, H.make_mannequin(900_000, "train").vertices)
    # Different seeds or splits give different characters.
    assert not np.array_equal(m[0].vertices[:50], m[1].vertices[:50])
    assert H.sample_params("robot", 3, "train") != H.sample_params("robot", 3, "test")


def _max_rigid_residual(rest: np.ndarray, posed: np.ndarray) -> float:
    """Largest distance between ``posed`` and the best rigid motion of ``rest`` (Kabsch)."""
    a, b = rest - rest.mean(0), posed - posed.mean(0)
    u, _, vt = np.linalg.svd(a.T @ b)
    d = np.sign(np.linalg.det(u @ vt))
    r = u @ np.diag([1, 1, d]) @ vt
    return float(np.linalg.norm(a @ r - b, axis=1).max())


def test_robot_weights_rigid_and_pieces_move_rigidly(made):
    poses = sample_poses(3, seed=17)
    for split in H.SPLITS:
        for c in made[("robot", split)]:
            w = c.weights
            assert np.all((w == 0) | (w == 1)) and np.all(w.sum(1) == 1)  # one-hot
            with torch.no_grad():
                P = pose_character(c, poses).vertices.numpy()
            rest = np.broadcast_to(c.vertices, P.shape)
            assert els(P, rest, c.faces).score > 1 - 1e-5
            for r, f in _pieces(c):
                s, e = r["start"], r["stop"]
                assert r["kind"] == "rigid" and len(r["joints"]) == 1
                assert np.all(w[s:e, J(r["joints"][0])] == 1), r["name"]
                # Per piece, float32 posing noise (~1e-7 m) is ~1e-5 of a 3 mm edge: the strict
                # test of rigidity is the residual of the best rigid motion, in metres.
                assert min(els(P[:, s:e], rest[:, s:e], f).per_item) > 1 - 1e-4, r["name"]
                for p in P:
                    assert _max_rigid_residual(c.vertices[s:e].astype(np.float64), p[s:e]) < 1e-5 * c.height


def test_mannequin_weights_blend_only_inside_balls(made):
    poses = sample_poses(3, seed=18)
    for split in H.SPLITS:
        for c in made[("mannequin", split)]:
            w = c.weights.astype(np.float64)
            np.testing.assert_allclose(w.sum(1), 1.0, atol=1e-6)
            blended = w.max(1) < 1 - 1e-6
            in_ball = np.zeros(c.num_vertices, bool)
            with torch.no_grad():
                P = pose_character(c, poses).vertices.numpy()
            n_balls = 0
            for r, f in _pieces(c):
                s, e = r["start"], r["stop"]
                if r["kind"] == "ball":
                    n_balls += 1
                    in_ball[s:e] = True
                    parent, child = (J(n) for n in r["joints"])
                    # The ball sits on its child joint, within its radius; weights only on the two
                    # joints, parent at one pole, child at the other, 50/50 at the centre plane.
                    np.testing.assert_allclose(r["center"], c.joints[child], atol=1e-5)
                    d = np.linalg.norm(c.vertices[s:e] - c.joints[child], axis=1)
                    assert d.max() < 1.001 * r["radius"] + 1e-6
                    assert np.allclose(w[s:e, parent] + w[s:e, child], 1.0, atol=1e-6)
                    assert w[s:e, parent].max() > 0.99 and w[s:e, child].max() > 0.99
                    assert blended[s:e].mean() > 0.5
                else:
                    assert not blended[s:e].any(), r["name"]
                    for p in P:
                        assert (
                            _max_rigid_residual(c.vertices[s:e].astype(np.float64), p[s:e]) < 1e-5 * c.height
                        )
            rigid = ~in_ball[c.faces].any(1)
            rest = np.broadcast_to(c.vertices, P.shape)
            assert els(P, rest, c.faces[rigid]).score > 1 - 1e-5
            assert els(P, rest, c.faces).score < 1 - 1e-3  # the balls do bend
            assert n_balls >= 12
            assert blended.any() and not (blended & ~in_ball).any()


def test_height_floor_and_pelvis(made):
    for (fam, split), chars in made.items():
        lo, hi = H.RANGES[split][fam]["height"]
        for c in chars:
            h = c.meta["params"]["height"]
            assert lo <= h <= hi
            assert c.height == pytest.approx(h, rel=1e-5)
            y = c.vertices[:, 1]
            assert abs(float(y.min())) < 1e-6  # feet on y = 0
            # What touches the floor is the feet.
            labels = c.part_labels()
            low = y < 0.002 * c.height
            feet = {HUMAN.part_index("foot.L"), HUMAN.part_index("foot.R")}
            assert set(np.unique(labels[low])) == feet, c.name
            np.testing.assert_allclose(c.joints[J("pelvis"), [0, 2]], 0.0, atol=1e-6)


def test_t_pose_and_rig_fits_pieces(made):
    for chars in made.values():
        for c in chars:
            jt = c.joints.astype(np.float64)
            for s, sx in (("L", 1.0), ("R", -1.0)):
                # Arms straight along +-X: shoulder, elbow and wrist on one line along X.
                arm = jt[[J(f"upperarm.{s}"), J(f"lowerarm.{s}"), J(f"wrist.{s}")]]
                assert np.ptp(arm[:, 1]) < 1e-4 * c.height and np.ptp(arm[:, 2]) < 1e-4 * c.height
                assert np.all(np.diff(arm[:, 0]) * sx > 0)
            # Left/right mirror images.
            np.testing.assert_allclose(jt[HUMAN.mirror_joint] * [-1, 1, 1], jt, atol=1e-5)
            # The limb pieces lie along the bones of the rig they are skinned to.
            for r, _ in _pieces(c):
                if r["name"] not in (
                    "upperarm.L",
                    "forearm.L",
                    "thigh.R",
                    "shin.R",
                    "upperleg.L",
                    "lowerarm.R",
                ):
                    continue
                j = J(r["joints"][0])
                child = int(np.flatnonzero(HUMAN.parents == j)[0])
                a, b = jt[j], jt[child]
                v = c.vertices[r["start"] : r["stop"]].astype(np.float64)
                t = (v - a) @ (b - a) / ((b - a) @ (b - a))
                off = np.linalg.norm(v - a - t[:, None] * (b - a), axis=1)
                assert t.min() > -0.2 and t.max() < 1.2, r["name"]
                assert off.max() < 0.12 * c.height, r["name"]


def test_facing_plus_z(made):
    for chars in made.values():
        for c in chars:
            labels = c.part_labels()
            for s in "LR":
                foot = c.vertices[labels == HUMAN.part_index(f"foot.{s}")]
                ankle_z = c.joints[J(f"foot.{s}"), 2]
                assert foot[:, 2].max() - ankle_z > 1.5 * (ankle_z - foot[:, 2].min()), c.name  # toes forward
            front = [r for r, _ in _pieces(c) if r["name"] in ("visor", "lens")]
            if c.meta["family"] == "robot":
                # The visor / lens is in front of the head, and its front-most face looks to +Z.
                (r,) = front
                v = c.vertices.astype(np.float64)
                f = [f + r["start"] for rr, f in _pieces(c) if rr is r][0]
                centre = v[f].mean(1)
                tri = v[f[np.argmax(centre[:, 2])]]
                n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
                assert n[2] / np.linalg.norm(n) > 0.9
                head = v[labels == HUMAN.part_index("head")]
                assert v[r["start"] : r["stop"], 2].mean() > head[:, 2].mean()


def test_variants_and_ranges():
    for fam in H.FAMILIES:
        cov = H.range_coverage(fam)
        assert min(cov.values()) >= 0.8 - 1e-9, cov  # training covers most of every test range
        assert set(H.RANGES["train"][fam]) == set(H.RANGES["test"][fam])
        choice, option = H.TEST_ONLY[fam]
        train = [H.sample_params(fam, s, "train") for s in range(120)]
        test = [H.sample_params(fam, s, "test") for s in range(120)]
        assert all(p[choice] != option for p in train)
        assert sum(p[choice] == option for p in test) > 10
        for split, ps in (("train", train), ("test", test)):
            for k, (lo, hi) in H.RANGES[split][fam].items():
                assert all(lo <= p[k] <= hi for p in ps), k
    robots = [H.sample_params("robot", s) for s in range(120)]
    assert {p["variant"] for p in robots} == {"robot", "mech"}
    assert {p["head_kind"] for p in robots} == {"box", "dome", "cylinder"}
    with pytest.raises(ValueError, match="split"):
        H.sample_robots(1, 0, split="val")
    with pytest.raises(ValueError, match="family"):
        H.sample_hardsurface("dragon", 1, 0)


def test_meta_roundtrip_and_speed(made, tmp_path):
    c = made[("mannequin", "test")][0]
    c.save(tmp_path / "m.npz")
    back = Character.load(tmp_path / "m.npz")
    assert back.meta["params"] == c.meta["params"] and back.meta["pieces"] == c.meta["pieces"]
    for fam in H.FAMILIES:
        t0 = time.perf_counter()
        H.sample_hardsurface(fam, 4, 77, "test")
        per = (time.perf_counter() - t0) / 4
        assert per < 0.5, (fam, per)  # well under 1 s per character on one core
