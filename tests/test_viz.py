"""Tests of :mod:`zptlib.viz`: every backend available here draws, colours are right, bad input fails."""

from __future__ import annotations

import time

import numpy as np
import pytest
from matplotlib.colors import rgb_to_hsv

from zptlib import viz

BACKENDS = ["static", "matplotlib"]


def _backend(name: str) -> str:
    # The GL backend is tested wherever a GL works; matplotlib is forced and always available.
    if name == "static" and viz.gl_window() is None:
        pytest.skip("no off-screen OpenGL (EGL/OSMesa) on this machine")
    return name


def tetra(centre=(0.0, 0.0, 0.0), size=0.3):
    """A tetrahedron: (4, 3) float32 vertices, (4, 3) int64 faces."""
    v = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], np.float32) * size / 2
    f = np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]], np.int64)
    return v + np.asarray(centre, np.float32), f


def two_tetras(gap=0.5):
    """Two tetrahedra at x = -gap (label 0) and x = +gap (label 1) in one mesh, with vertex labels."""
    (va, fa), (vb, fb) = tetra((-gap, 1.0, 0.0)), tetra((gap, 1.0, 0.0))
    return (np.vstack([va, vb]), np.vstack([fa, fb + 4])), np.repeat([0, 1], 4)


def _foreground(img: np.ndarray) -> np.ndarray:
    return (np.abs(img.astype(int) - 255).sum(-1) > 30)


def _hue_mask(img: np.ndarray, rgb) -> np.ndarray:
    """Pixels whose hue is that of ``rgb`` (shading changes brightness, not hue)."""
    hsv = rgb_to_hsv(img / 255.0)
    target = rgb_to_hsv(np.asarray(rgb, float)[None] / 255.0)[0, 0]
    dh = np.abs(hsv[..., 0] - target)
    return (np.minimum(dh, 1 - dh) < 0.04) & (hsv[..., 1] > 0.4) & (hsv[..., 2] > 0.15)


@pytest.mark.parametrize("backend", BACKENDS)
def test_two_meshes_render_non_blank_image_of_requested_size(backend):
    backend = _backend(backend)
    img = viz.show_meshes([tetra(), tetra((0, 0, 0), 0.5)], titles=["small", "big"],
                          window_size=(400, 300), backend=backend, return_image=True)
    assert img.shape == (300, 400, 3) and img.dtype == np.uint8
    fg = _foreground(img)
    assert img.std() > 5
    # Each subplot drew its mesh, and the bigger tetrahedron covers more pixels (shared camera).
    left, right = fg[:, :200].mean(), fg[:, 200:].mean()
    assert 0.01 < left < right


@pytest.mark.parametrize("backend", BACKENDS)
def test_categorical_labels_get_distinct_colours_on_the_expected_side(backend):
    backend = _backend(backend)
    mesh, labels = two_tetras()
    img = viz.show_meshes(mesh, scalars=labels, window_size=(300, 200), backend=backend,
                          return_image=True)
    blue, orange = _hue_mask(img, viz.PALETTE[0]), _hue_mask(img, viz.PALETTE[1])
    assert blue.mean() > 0.005 and orange.mean() > 0.005
    # Front view from +Z with Y up puts +X (label 1) on the right.
    cols = np.arange(img.shape[1])
    assert (cols * blue).sum() / blue.sum() < 150 < (cols * orange).sum() / orange.sum()
    back = viz.show_meshes(mesh, scalars=labels, window_size=(300, 200), camera="back",
                           backend=backend, return_image=True)
    assert (cols * _hue_mask(back, viz.PALETTE[1])).sum() / _hue_mask(back, viz.PALETTE[1]).sum() < 150


def test_label_palette_is_distinct_and_stable():
    rgb = viz.label_colours(np.arange(20)).astype(int)
    assert rgb.shape == (20, 3) and len(np.unique(rgb, axis=0)) == 20
    dist = np.linalg.norm(rgb[:, None] - rgb[None], axis=-1) + np.eye(20) * 1e9
    assert dist.min() > 25
    assert (viz.label_colours([3, 23]) == viz.PALETTE[3]).all()  # wraps, same label same colour
    assert len(np.unique(viz.label_colours(np.array([True, False])), axis=0)) == 2
    assert (viz.label_colours([-1]) == viz.label_colours([-5])).all()


@pytest.mark.parametrize("backend", BACKENDS)
def test_inputs_points_and_float_scalars(backend):
    torch = pytest.importorskip("torch")
    trimesh = pytest.importorskip("trimesh")
    backend = _backend(backend)
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.3)
    v, f = tetra()
    pts = np.random.default_rng(0).uniform(-0.5, 0.5, (300, 3))
    height = sphere.vertices[:, 1].copy()
    height[:5] = np.nan
    img = viz.show_meshes(
        [sphere, (torch.tensor(v), torch.tensor(f)), None, (v, f)],
        scalars=[height, None, None, np.arange(4)],  # per vertex float, none, -, per face labels
        points=[None, (pts, np.linalg.norm(pts, axis=1) < 0.3), pts, (pts, np.zeros((300, 3)))],
        titles=["float", "torch + occupancy", "points only", "per face"], ncols=2,
        camera="3/4", backend=backend, return_image=True)
    assert img.shape == (840, 600, 3)
    for cell in (img[:420, :300], img[:420, 300:], img[420:, :300], img[420:, 300:]):
        assert _foreground(cell).mean() > 0.01


def test_single_mesh_and_gallery_forms():
    tri = ([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [[0, 1, 2]])  # plain lists
    assert viz.show_meshes(tri, backend="matplotlib", return_image=True).shape == (420, 300, 3)
    pair = (tetra(), tetra((1, 0, 0)))  # a tuple of two meshes is a gallery, not (V, F)
    assert viz.show_meshes(pair, backend="matplotlib", return_image=True).shape == (420, 600, 3)


def test_returns_none_by_default_and_writes_png(tmp_path):
    import matplotlib.image

    out = tmp_path / "m.png"
    assert viz.show_meshes(tetra(), backend="matplotlib", filename=out, window_size=(120, 90)) is None
    assert matplotlib.image.imread(out).shape[:2] == (90, 120)


@pytest.mark.parametrize(
    "mesh, kwargs, message",
    [
        ((tetra()[0], tetra()[1] + 1), {}, r"faces index vertex 4, outside 0\.\.3"),
        ((tetra()[0], -tetra()[1]), {}, r"faces index vertex -3"),
        ((np.where(np.eye(4, 3) > 0, np.nan, 0.0), tetra()[1]), {}, r"3 vertices are NaN or inf"),
        ((np.zeros((4, 2)), tetra()[1]), {}, r"vertices must be a numeric \(V, 3\)"),
        ((tetra()[0], np.zeros((2, 4), int)), {}, r"faces must have shape \(F, 3\)"),
        ((tetra()[0], tetra()[1].astype(float)), {}, r"faces must be an integer array"),
        (tetra(), {"scalars": np.zeros(5)}, r"scalars 0: expected shape \(4,\)"),
        (tetra(), {"points": np.zeros((3, 2))}, r"points 0: expected a finite \(P, 3\)"),
        (tetra(), {"points": (np.zeros((3, 3)), np.zeros(2))}, r"points 0: values must be"),
        (tetra(), {"titles": ["a", "b"]}, r"2 titles for 1 meshes"),
        ([tetra(), tetra()], {"scalars": np.zeros(4)}, r"one entry per mesh"),
        (tetra(), {"camera": "top"}, r"camera must be one of"),
        (tetra(), {"camera": (0, 0, 0)}, r"non-zero finite 3-vector"),
        (tetra(), {"backend": "vulkan"}, r"plot backend must be one of"),
        ([], {}, r"no meshes"),
        ("cube", {}, r"expected \(vertices, faces\)"),
    ],
)
def test_bad_input_raises_clear_value_error(mesh, kwargs, message):
    with pytest.raises(ValueError, match=message):
        viz.show_meshes(mesh, **{"backend": "matplotlib", **kwargs})


def test_backend_choice(monkeypatch):
    monkeypatch.delenv("ZPT_PLOT_BACKEND", raising=False)
    monkeypatch.setenv("CI", "true")
    assert viz.resolve_backend() in ("static", "matplotlib")  # never interactive under CI
    monkeypatch.setenv("ZPT_PLOT_BACKEND", "matplotlib")
    assert viz.resolve_backend() == "matplotlib"
    assert viz.resolve_backend("matplotlib") == "matplotlib"
    # Outside a Jupyter kernel "interactive" degrades instead of failing.
    assert viz.resolve_backend("interactive") in ("static", "matplotlib")
    monkeypatch.setenv("ZPT_PLOT_BACKEND", "nope")
    with pytest.raises(ValueError, match="ZPT_PLOT_BACKEND"):
        viz.resolve_backend()


def test_without_gl_falls_back_to_matplotlib_with_one_notice(monkeypatch, capsys):
    monkeypatch.setattr(viz, "_gl_cache", [None])
    monkeypatch.setattr(viz, "_noticed", set())
    for _ in range(2):
        img = viz.show_meshes(tetra(), backend="static", window_size=(100, 80), return_image=True)
        assert img.shape == (80, 100, 3) and _foreground(img).mean() > 0.01
    assert capsys.readouterr().err.count("no working OpenGL") == 1


def test_gl_probe_survives_a_crashing_renderer(monkeypatch):
    # A driver that segfaults must only take the child process down.
    monkeypatch.setattr(viz, "_PROBE", "import ctypes; ctypes.string_at(0)")
    assert viz._probe("vtkEGLRenderWindow") is None


def test_gl_window_is_cached():
    first = viz.gl_window()
    t = time.perf_counter()
    assert viz.gl_window() == first
    assert time.perf_counter() - t < 0.01


@pytest.mark.parametrize("backend", BACKENDS)
def test_gallery_of_four_14k_vertex_meshes_is_fast(backend):
    trimesh = pytest.importorskip("trimesh")
    backend = _backend(backend)
    s = trimesh.creation.uv_sphere(radius=0.3, count=[84, 84])
    assert 13000 < len(s.vertices) < 16000
    meshes = [(s.vertices * [1, 3, 1], s.faces)] * 4
    scalars = [None, (s.vertices[:, 1] * 10).astype(int), s.vertices[:, 1], None]
    viz.show_meshes(meshes[:1], backend=backend, window_size=(64, 64))  # one-off GL start-up
    # CPU time of this process (llvmpipe's threads included), so a busy CI runner does not flake.
    t = time.process_time()
    img = viz.show_meshes(meshes, scalars=scalars, backend=backend, return_image=True)
    assert time.process_time() - t < 3.0
    assert img.shape == (420, 1200, 3)
