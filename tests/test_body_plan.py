"""zptlib.pipeline.body_plan: bipeds and quadrupeds told apart on raw meshes in any frame, their up and head
axes found, non-characters not called quadrupeds, bad input refused (docs/quadrupeds.md, "Telling a
biped from a quadruped", has the full measurement)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial import ConvexHull, Delaunay
from scipy.spatial.transform import Rotation

from tests.mesh_helpers import axis_rotations, box, box_quadruped, concat
from zptlib.pipeline import body_plan as bp

ZUP = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # canonical (x, y, z) -> Blender (x, -z, y)


def axis_name(d) -> str:
    k = int(np.argmax(np.abs(d)))
    return ("+" if d[k] > 0 else "-") + "xyz"[k]


@pytest.fixture(scope="module")
def bipeds(avatar):
    from data_gen.cartoon import make_character

    low = make_character("lowpoly", 4, "test")
    return {
        "average human": (avatar.vertices.astype(np.float64), avatar.faces.astype(np.int64)),
        "lowpoly": (low.vertices.astype(np.float64), low.faces.astype(np.int64)),
    }


@pytest.fixture(scope="module")
def animals():
    from data_gen.quadrupeds import make_quadruped

    return {
        kind: (c.vertices.astype(np.float64), c.faces.astype(np.int64))
        for kind, c in ((k, make_quadruped(k, 77, "test")) for k in ("dog", "horse", "hippo"))
    }


# --------------------------------------------------------------------------------------------------
# Bipeds and quadrupeds in raw frames
# --------------------------------------------------------------------------------------------------


def test_bipeds_in_six_up_axes_and_a_random_frame_in_centimetres(bipeds):
    rots = axis_rotations()
    for name, (v, f) in bipeds.items():
        # One rotation per up axis (y up, z up, ... each sign), facing varied with it.
        for r in (rots[0], rots[5], rots[9], rots[14], rots[18], rots[23]):
            res = bp.detect_body_plan(v @ r.T, f)
            assert res.kind == "biped", (name, r, res.reasons)
            assert res.up_axis == axis_name(r @ [0, 1.0, 0]), (name, res.up_axis)
            assert res.forward is None and res.contacts == 2 and 0 < res.confidence <= 1
        rot = Rotation.from_euler("xyz", [31, -58, 12], degrees=True).as_matrix()
        res = bp.detect_body_plan(100.0 * v @ rot.T + [300.0, -20.0, 5000.0], f)
        assert res.kind == "biped" and res.up_axis is None  # rotated off every file axis
        assert float(res.up @ (rot @ [0, 1.0, 0])) > np.cos(np.radians(3))


@pytest.mark.slow
def test_quadrupeds_in_axis_frames_with_their_head_axis(animals):
    for kind, (v, f) in animals.items():
        # All 24 for the horse (whose raised head tilts its principal axes), every fourth for the others.
        for r in axis_rotations()[:: 1 if kind == "horse" else 4]:
            res = bp.detect_body_plan(v @ r.T, f)
            assert res.kind == "quadruped", (kind, r, res.reasons)
            assert res.up_axis == axis_name(r @ [0, 1.0, 0])
            assert res.forward_axis == axis_name(r @ [0, 0, 1.0]), (kind, r, res.head_share)
            # left = up x forward is the animal's left, the +x of docs/quadrupeds.md.
            np.testing.assert_allclose(res.left, r @ [1.0, 0, 0], atol=0.02)
            assert res.contacts == 4 and res.front_back_groups == 2


def test_quadrupeds_rotated_scaled_and_moved(animals):
    rng = np.random.default_rng(3)
    for kind, (v, f) in animals.items():
        for scale in (1.0, 100.0, 1000.0):
            rot = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
            res = bp.detect_body_plan(scale * v @ rot.T + rng.normal(0, 10 * scale, 3), f)
            assert res.kind == "quadruped", (kind, scale, res.reasons)
            assert float(res.up @ (rot @ [0, 1.0, 0])) > np.cos(np.radians(3))
            assert float(res.forward @ (rot @ [0, 0, 1.0])) > np.cos(np.radians(15))
            # Extents along (left, up, forward) in file units: body length 1 m (plus the tail).
            assert 1.0 * scale < res.extents[2] < 1.6 * scale and res.extents[1] < res.extents[2]


def test_detection_is_rotation_equivariant_and_deterministic(animals):
    v, f = animals["dog"]
    a = bp.detect_body_plan(v, f, seed=5)
    b = bp.detect_body_plan(v, f, seed=5)
    assert a.head_share == b.head_share and np.array_equal(a.up, b.up)
    rot = Rotation.from_euler("zyx", [40, 70, -25], degrees=True).as_matrix()
    c = bp.detect_body_plan(v @ rot.T, f, seed=5)
    np.testing.assert_allclose(c.up, rot @ a.up, atol=1e-6)
    np.testing.assert_allclose(c.forward, rot @ a.forward, atol=0.05)


# --------------------------------------------------------------------------------------------------
# Non-characters
# --------------------------------------------------------------------------------------------------


def test_boxes_balls_rings_and_a_table_are_not_quadrupeds():
    import trimesh

    legs = [box([x, 0.35, z], [0.06, 0.7, 0.06]) for x in (-0.5, 0.5) for z in (-0.3, 0.3)]
    shapes = {
        "box": box([0, 0.5, 0], [0.5, 1.0, 0.3]),
        "ball": (trimesh.creation.icosphere(3).vertices, trimesh.creation.icosphere(3).faces),
        "torus": (trimesh.creation.torus(1.0, 0.3).vertices, trimesh.creation.torus(1.0, 0.3).faces),
        "table": concat(box([0, 0.72, 0], [1.2, 0.05, 0.8]), *legs),
    }
    for name, (v, f) in shapes.items():
        for r in axis_rotations()[::8]:
            res = bp.detect_body_plan(np.asarray(v) @ r.T, f)
            assert res.kind == "unknown", (name, res.reasons)
            assert res.forward is None and res.reasons
    # The table stands on four legs but has no head end: the reason says so.
    assert "no head end" in bp.detect_body_plan(*shapes["table"]).reasons[-1]


def test_the_box_quadruped_of_the_robustness_tests_is_a_quadruped_facing_its_head():
    """tests/test_robustness.py's horizontal body on four legs, head box at +z."""
    v, f = box_quadruped()
    res = bp.detect_body_plan(v @ ZUP.T, f)
    assert res.kind == "quadruped" and res.up_axis == "+z" and res.forward_axis == "-y"  # ZUP: +z -> -y


# --------------------------------------------------------------------------------------------------
# Bad input, inputs unchanged
# --------------------------------------------------------------------------------------------------


def test_bad_input_raises_a_clear_value_error(bipeds):
    v, f = bipeds["lowpoly"]
    with pytest.raises(ValueError, match="no faces"):
        bp.detect_body_plan(v, np.zeros((0, 3), dtype=np.int64))
    bad = v.copy()
    bad[7, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        bp.detect_body_plan(bad, f)
    flat = v.copy()
    flat[:, 2] = 0.0
    with pytest.raises(ValueError, match="flat"):
        bp.detect_body_plan(flat, f)
    # A sheet rotated off the file axes is flat too (its axis-aligned extents are not).
    rot = Rotation.from_euler("xyz", [35, 20, 50], degrees=True).as_matrix()
    with pytest.raises(ValueError, match="flat"):
        bp.detect_body_plan(flat @ rot.T, f)
    with pytest.raises(ValueError, match="integer"):
        bp.detect_body_plan(v, f.astype(np.float64))
    with pytest.raises(ValueError, match="out of range"):
        bp.detect_body_plan(v, np.array([[0, 1, len(v)]]))


def test_inputs_are_not_modified(animals):
    v, f = animals["horse"]
    v32 = (v @ ZUP.T).astype(np.float32)
    f32 = f.astype(np.int32)
    before = v32.copy(), f32.copy()
    res = bp.detect_body_plan(v32, f32)
    assert res.kind == "quadruped"
    assert np.array_equal(v32, before[0]) and np.array_equal(f32, before[1])
    assert v32.dtype == np.float32 and f32.dtype == np.int32


# --------------------------------------------------------------------------------------------------
# Pieces against slow references
# --------------------------------------------------------------------------------------------------


def test_resting_sides_are_the_facets_a_brute_force_ray_cast_leaves_through():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(150, 3)) * [2.0, 1.0, 0.5]
    hull = ConvexHull(pts)
    c = pts.mean(0)
    tri = pts[hull.simplices]
    areas = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    fast = bp._resting_sides(c, hull.equations, areas, chunk=37)  # a chunk size that does not divide H

    def exit_facet(d):
        """Reference: intersect the ray c + t d with every facet triangle."""
        for k, tri in enumerate(hull.simplices):
            a, b, e = pts[tri]
            try:
                u, w, t = np.linalg.solve(np.column_stack([b - a, e - a, -d]), c - a)
            except np.linalg.LinAlgError:
                continue
            if u >= -1e-9 and w >= -1e-9 and u + w <= 1 + 1e-9 and t > 0:
                return k
        raise AssertionError("the ray leaves the hull somewhere")

    slow = []
    for k, n in enumerate(hull.equations[:, :3]):
        if np.allclose(hull.equations[exit_facet(n)], hull.equations[k], atol=1e-9):
            if all(float(-n @ w) < np.cos(np.radians(2.0)) for w in slow):
                slow.append(-n)
    assert len(fast) == min(len(slow), bp.MAX_SIDES) and len(slow) >= 1
    for u in fast:
        assert max(float(u @ w) for w in slow) > 1 - 1e-9
    # A box rests on its six faces, the largest (the 4 x 6 faces, normal to x) first.
    corners = np.array(list(itertools.product((-1, 1), (-2, 2), (-3, 3))), dtype=float)
    box_hull = ConvexHull(corners)
    t = corners[box_hull.simplices]
    box_areas = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    sides = bp._resting_sides(np.zeros(3), box_hull.equations, box_areas)
    assert sorted(axis_name(u) for u in sides) == sorted(["+x", "-x", "+y", "-y", "+z", "-z"])
    assert {axis_name(u) for u in sides[:2]} == {"+x", "-x"}


def test_inside_agrees_with_a_delaunay_containment_test():
    rng = np.random.default_rng(1)
    feet = [rng.normal(size=(30, 2)) * 0.05 + c for c in ([0, 0], [1, 0], [0, 0.6], [1, 0.6])]
    tri = Delaunay(np.concatenate(feet))
    for q in rng.uniform(-0.5, 1.5, size=(200, 2)):
        d = bp._inside(q, feet)
        if abs(d) > 1e-9:
            assert (d > 0) == (tri.find_simplex(q) >= 0)
    # Two feet: a segment, every point outside by its distance to it.
    assert bp._inside(
        np.array([0.5, 0.3]), [np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]])]
    ) == pytest.approx(-0.3)


def test_contact_labels_match_a_flood_fill():
    rng = np.random.default_rng(2)
    xy = np.concatenate([rng.uniform(0, 0.1, (300, 2)) + o for o in ([0, 0], [0.5, 0], [0.5, 0.5])])
    lab, n = bp._label(xy, np.array([-0.02, -0.02]), 0.02, (40, 40))
    # Reference: single-linkage with the same grid neighbourhood (cells touching, diagonals too).
    cells = {tuple(c) for c in ((xy + 0.02) / 0.02).astype(int)}
    seen, comps = set(), 0
    for c in cells:
        if c in seen:
            continue
        comps += 1
        stack = [c]
        while stack:
            x = stack.pop()
            if x in seen:
                continue
            seen.add(x)
            stack += [
                (x[0] + i, x[1] + j) for i in (-1, 0, 1) for j in (-1, 0, 1) if (x[0] + i, x[1] + j) in cells
            ]
    assert n == comps == 3 and len(np.unique(lab)) == 3


# --------------------------------------------------------------------------------------------------
# Two-legged creatures (docs/creatures_body_plan.md)
# --------------------------------------------------------------------------------------------------


def test_kinds_keep_their_order_with_creature_third():
    assert bp.KINDS == ("biped", "quadruped", "creature", "unknown")


@pytest.fixture(scope="module")
def creatures():
    from data_gen.creatures import FAMILIES, make_creature

    return {
        fam: (c.vertices.astype(np.float64), c.faces.astype(np.int64))
        for fam, c in ((fam, make_creature(fam, 0, "train")) for fam in FAMILIES)
    }


def test_creatures_of_every_family_in_random_frames_stand_up_with_their_head_found(creatures):
    """Canonical y up, head +z; rotated at random (one in centimetres) and moved."""
    rng = np.random.default_rng(11)
    for fam, (v, f) in creatures.items():
        for scale in (1.0, 100.0):
            rot = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
            res = bp.detect_body_plan(scale * v @ rot.T + rng.normal(0, 5 * scale, 3), f)
            assert res.kind == "creature", (fam, scale, res.reasons)
            assert float(res.up @ (rot @ [0, 1.0, 0])) > np.cos(np.radians(20)), (fam, res.reasons)
            assert float(res.forward @ (rot @ [0, 0, 1.0])) > np.cos(np.radians(20)), (fam, res.reasons)
            np.testing.assert_allclose(res.left, np.cross(res.up, res.forward), atol=1e-9)
            assert abs(float(res.up @ res.forward)) < 1e-9 and 0 <= res.confidence <= 1


def test_a_creature_in_a_file_frame_names_its_axes(creatures):
    v, f = creatures["raptor"]
    res = bp.detect_body_plan(v @ ZUP.T, f)  # Blender: z up, the head (+z) along -y
    assert res.kind == "creature" and res.up_axis == "+z" and res.forward_axis == "-y", res.reasons


def test_a_synthetic_human_stays_a_biped(bipeds):
    v, f = bipeds["average human"]
    rot = Rotation.from_euler("xyz", [20, 75, -40], degrees=True).as_matrix()
    res = bp.detect_body_plan(v @ rot.T, f)
    assert res.kind == "biped" and res.forward is None, res.reasons
    assert float(res.up @ (rot @ [0, 1.0, 0])) > np.cos(np.radians(3))
