"""The single 3D plot helper of the kit: a gallery of triangle meshes, optional points and scalars.

Every 3D figure of the kit goes through :func:`show_meshes`. What it produces depends on where it runs:

- ``interactive``: a trame widget (pyvista's ``trame`` jupyter backend), inside a Jupyter kernel
  that is not CI and has a working OpenGL;
- ``static``: a PNG rendered off-screen by VTK and displayed as an image output;
- ``matplotlib``: the same picture drawn by mplot3d (decimated mesh, same colours), used when no
  OpenGL works, so that no notebook fails for lack of a GL driver.

The environment variable ``ZPT_PLOT_BACKEND`` (``auto`` | ``interactive`` | ``static`` |
``matplotlib``) or the ``backend`` argument overrides the choice; ``auto`` means interactive in a
Jupyter kernel, static under CI (``CI`` set) or outside a kernel.

Canonical frame (see :mod:`zptlib.frame`): metres, Y up, the character faces +Z, so the default
``camera="front"`` looks from +Z towards -Z with Y up and the character's left hand (+X) on the
right of the picture.
"""

from __future__ import annotations

import io
import math
import os
import subprocess
import sys
from typing import Any, Sequence

import numpy as np

__all__ = ["show_meshes", "label_colours", "gl_window", "resolve_backend", "PALETTE", "BACKENDS"]

BACKENDS = ("auto", "interactive", "static", "matplotlib")

#: Categorical colours, ``(20, 3) uint8``: tab20 with its dark shades first, so labels 0-9 are the
#: ten well separated tab10 hues and only labels 10-19 use the lighter variants.
PALETTE = np.array(
    [[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189],
     [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207],
     [174, 199, 232], [255, 187, 120], [152, 223, 138], [255, 152, 150], [197, 176, 213],
     [196, 156, 148], [247, 182, 210], [199, 199, 199], [219, 219, 141], [158, 218, 229]],
    dtype=np.uint8,
)
_MESH_RGB = np.array([190, 197, 210], dtype=np.uint8)  # neutral blue-grey: reads as "unlabelled"
_POINT_RGB = np.array([40, 40, 40], dtype=np.uint8)
_NAN_RGB = np.array([160, 160, 160], dtype=np.uint8)  # negative labels and NaN values
_CAMERAS = {
    "front": (0.0, 0.0, 1.0),
    "back": (0.0, 0.0, -1.0),
    "side": (1.0, 0.0, 0.0),  # from the character's left (+X)
    "3/4": (math.sin(math.radians(40)), 0.3, math.cos(math.radians(40))),
}
_MPL_FACE_BUDGET = 16000  # total faces drawn by mplot3d: keeps a 4-mesh gallery around a second

_gl_cache: list[str | None] = []  # [] = not probed yet, [None] = no GL, [name] = working window
_noticed: set[str] = set()


def _notice(msg: str) -> None:
    # stderr, once per process: a notebook's stdout stays the same on machines with and without GL.
    if msg not in _noticed:
        _noticed.add(msg)
        print(f"zptlib.viz: {msg}", file=sys.stderr)


# --------------------------------------------------------------------------------------------
# Environment: which OpenGL works, which backend to use
# --------------------------------------------------------------------------------------------

_PROBE = """
import vtkmodules.vtkRenderingOpenGL2, vtkmodules.vtkRenderingCore as rc, vtkmodules.vtkFiltersSources as fs
from vtkmodules.util.numpy_support import vtk_to_numpy
w = rc.vtkRenderWindow(); w.SetOffScreenRendering(1); w.SetSize(48, 48)
r = rc.vtkRenderer(); r.SetBackground(1, 1, 1); w.AddRenderer(r)
src = fs.vtkSphereSource(); m = rc.vtkPolyDataMapper(); m.SetInputConnection(src.GetOutputPort())
a = rc.vtkActor(); a.SetMapper(m); a.GetProperty().SetColor(0.8, 0.2, 0.2); r.AddActor(a)
w.Render()
f = rc.vtkWindowToImageFilter(); f.SetInput(w); f.Update()
img = vtk_to_numpy(f.GetOutput().GetPointData().GetScalars())
print("ZPT_GL", w.GetClassName(), float(img.std()))
"""


def _probe(window: str | None, timeout: float = 60.0) -> str | None:
    """Render a sphere in a child process with ``VTK_DEFAULT_OPENGL_WINDOW=window`` (None: VTK's
    own choice); return the render window class if the picture is not blank."""
    env = dict(os.environ)
    env.pop("VTK_DEFAULT_OPENGL_WINDOW", None)
    if window:
        env["VTK_DEFAULT_OPENGL_WINDOW"] = window
    try:
        # A child process because a missing driver makes VTK segfault, which would kill the kernel.
        out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                             text=True, timeout=timeout).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0] == "ZPT_GL" and float(parts[2]) > 5.0:
            return parts[1]
    return None


def gl_window() -> str | None:
    """Find, once per process, a VTK render window that draws off-screen here.

    Candidates, tried each in a child process: the user's ``VTK_DEFAULT_OPENGL_WINDOW``, VTK's
    native window (when there is a display, or not on Linux), then EGL and OSMesa. The first that
    renders a non-blank picture is exported in ``VTK_DEFAULT_OPENGL_WINDOW`` for this process.

    Returns
    -------
    str or None
        The VTK class name, e.g. ``"vtkEGLRenderWindow"``; None if no OpenGL works.
    """
    if _gl_cache:
        return _gl_cache[0]
    user = os.environ.get("VTK_DEFAULT_OPENGL_WINDOW") or None
    has_display = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    candidates: list[str | None] = [user] if user else []
    if has_display or not sys.platform.startswith("linux"):
        candidates.append(None)
    if sys.platform.startswith("linux"):
        # Without a display VTK's default would try X, then OSMesa, and segfault if both are absent.
        candidates += ["vtkEGLRenderWindow", "vtkOSOpenGLRenderWindow"]
    found = None
    for cand in dict.fromkeys(candidates):
        found = _probe(cand)
        if found:
            if cand:
                os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = cand
            else:
                os.environ.pop("VTK_DEFAULT_OPENGL_WINDOW", None)
            break
    _gl_cache.append(found)
    return found


def _in_jupyter_kernel() -> bool:
    try:
        from IPython import get_ipython
    except ImportError:
        return False
    ip = get_ipython()
    return ip is not None and "IPKernelApp" in getattr(ip, "config", {})


def _truthy(value: str | None) -> bool:
    return (value or "").strip().lower() not in ("", "0", "false", "no", "off")


def resolve_backend(backend: str | None = None) -> str:
    """The backend a call will use: ``"interactive"``, ``"static"`` or ``"matplotlib"``.

    Parameters
    ----------
    backend : str, optional
        One of :data:`BACKENDS`; None reads ``ZPT_PLOT_BACKEND`` (default ``"auto"``). A backend
        that cannot work here degrades (interactive -> static -> matplotlib) with a notice.
    """
    choice = (backend or os.environ.get("ZPT_PLOT_BACKEND") or "auto").strip().lower()
    if choice not in BACKENDS:
        raise ValueError(f"plot backend must be one of {BACKENDS}, got {choice!r} "
                         "(from the backend argument or ZPT_PLOT_BACKEND)")
    if choice == "auto":
        choice = "interactive" if _in_jupyter_kernel() and not _truthy(os.environ.get("CI")) else "static"
    if choice == "interactive" and not _in_jupyter_kernel():
        _notice("interactive plots need a Jupyter kernel; rendering static images instead.")
        choice = "static"
    if choice in ("interactive", "static") and gl_window() is None:
        _notice("no working OpenGL (tried EGL and OSMesa); drawing with matplotlib instead.")
        choice = "matplotlib"
    return choice


# --------------------------------------------------------------------------------------------
# Input checking and colours
# --------------------------------------------------------------------------------------------

def _numpy(x: Any) -> np.ndarray:
    if hasattr(x, "detach"):  # torch tensor, without importing torch
        x = x.detach().cpu().numpy()
    return np.asarray(x)


def _as_mesh(mesh: Any, i: int) -> tuple[np.ndarray, np.ndarray]:
    if mesh is None:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int64)
    if hasattr(mesh, "regular_faces"):  # pyvista.PolyData
        mesh = mesh.triangulate()
        v, f = mesh.points, mesh.regular_faces
    elif hasattr(mesh, "vertices") and hasattr(mesh, "faces"):
        v, f = mesh.vertices, mesh.faces
    elif isinstance(mesh, (tuple, list)) and len(mesh) == 2:
        v, f = mesh
    else:
        raise ValueError(f"mesh {i}: expected (vertices, faces) or an object with .vertices and "
                         f".faces, got {type(mesh).__name__}")
    v, f = _numpy(v), _numpy(f)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise ValueError(f"mesh {i}: vertices must have shape (V, 3) with V > 0, got {v.shape}")
    if not np.issubdtype(v.dtype, np.number):
        raise ValueError(f"mesh {i}: vertices must be numeric, got dtype {v.dtype}")
    if not np.isfinite(v).all():
        raise ValueError(f"mesh {i}: vertices contain {int((~np.isfinite(v)).any(1).sum())} "
                         "rows with NaN or inf")
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"mesh {i}: faces must have shape (F, 3) (triangles), got {f.shape}")
    if f.size and not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"mesh {i}: faces must be an integer array, got dtype {f.dtype}")
    if f.size and (f.min() < 0 or f.max() >= len(v)):
        bad = f.min() if f.min() < 0 else f.max()
        raise ValueError(f"mesh {i}: faces index vertex {int(bad)}, outside 0..{len(v) - 1} "
                         f"(the mesh has {len(v)} vertices)")
    return v.astype(np.float64), f.astype(np.int64)


def _as_points(p: Any, i: int) -> tuple[np.ndarray, np.ndarray | None]:
    values = None
    if isinstance(p, (tuple, list)) and len(p) == 2:
        p, values = p
    xyz = _numpy(p).astype(np.float64)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"points {i}: expected shape (P, 3), got {xyz.shape}")
    if not np.isfinite(xyz).all():
        raise ValueError(f"points {i}: coordinates contain NaN or inf")
    if values is not None:
        values = _numpy(values)
        if len(values) != len(xyz) or values.ndim not in (1, 2):
            raise ValueError(f"points {i}: values must be (P,) or (P, 3) with P = {len(xyz)}, "
                             f"got {values.shape}")
    return xyz, values


def _per_item(arg: Any, n: int, name: str) -> list:
    # A list means one entry per mesh; anything else is a single entry for a single mesh.
    if arg is None:
        return [None] * n
    if isinstance(arg, list):
        if len(arg) != n:
            raise ValueError(f"{name} has {len(arg)} entries for {n} meshes")
        return arg
    if n != 1:
        raise ValueError(f"{name} must be a list with one entry per mesh ({n} meshes)")
    return [arg]


def _is_categorical(values: np.ndarray) -> bool:
    return values.dtype == bool or np.issubdtype(values.dtype, np.integer)


def label_colours(labels: Any, cmap: str | None = None) -> np.ndarray:
    """Colours of integer labels, the same in every plot: label ``k`` gets ``PALETTE[k % 20]``.

    Parameters
    ----------
    labels : (N,) int or bool array. Negative labels mean "unassigned" and are grey.
    cmap : str, optional
        A matplotlib colormap to use instead of :data:`PALETTE`, sampled at ``max(labels) + 1``
        evenly spaced colours.

    Returns
    -------
    (N, 3) uint8 RGB.
    """
    labels = _numpy(labels).astype(np.int64)
    palette = PALETTE
    if cmap is not None:
        import matplotlib

        k = max(int(labels.max(initial=0)) + 1, 2)
        palette = (matplotlib.colormaps[cmap].resampled(k)(np.arange(k))[:, :3] * 255).astype(np.uint8)
    out = palette[np.maximum(labels, 0) % len(palette)]
    out[labels < 0] = _NAN_RGB
    return out


def _continuous_colours(values: np.ndarray, cmap: str, clim: tuple[float, float]) -> np.ndarray:
    import matplotlib

    lo, hi = clim
    t = (values.astype(np.float64) - lo) / ((hi - lo) or 1.0)
    rgb = (matplotlib.colormaps[cmap](np.clip(t, 0, 1))[:, :3] * 255).astype(np.uint8)
    rgb[~np.isfinite(values)] = _NAN_RGB
    return rgb


# --------------------------------------------------------------------------------------------
# Public entry point
# --------------------------------------------------------------------------------------------

def show_meshes(
    meshes: Any,
    *,
    scalars: Any = None,
    points: Any = None,
    titles: Sequence[str] | str | None = None,
    cmap: str | None = None,
    clim: tuple[float, float] | None = None,
    ncols: int | None = None,
    window_size: tuple[int, int] | None = None,
    camera: str | Sequence[float] = "front",
    opacity: float | None = None,
    point_size: float = 6.0,
    backend: str | None = None,
    filename: str | os.PathLike | None = None,
    return_image: bool = False,
) -> np.ndarray | None:
    """Plot one or more triangle meshes side by side, one per subplot, with a shared camera.

    Parameters
    ----------
    meshes : mesh or list of meshes
        A mesh is ``(vertices, faces)`` with vertices ``(V, 3) float`` and faces ``(F, 3) int``
        (numpy or torch), an object with ``.vertices`` and ``.faces`` (e.g. ``trimesh.Trimesh``),
        a ``pyvista.PolyData``, or None for a subplot showing only points. A list is a gallery.
    scalars : array or list of arrays/None, optional
        Per mesh, ``(V,)`` per-vertex or ``(F,)`` per-face values (per-vertex wins if V == F).
        Integer or bool values are labels drawn with :func:`label_colours` (up to 20 distinct
        colours, negative = grey); float values use ``cmap`` over ``clim`` (NaN = grey).
    points : array, (array, values) or list of those/None, optional
        Per mesh, a point cloud ``(P, 3) float``, optionally with values ``(P,)`` (labels or
        floats, as ``scalars``; e.g. occupancy ``bool``: outside blue, inside orange) or
        ``(P, 3) uint8`` RGB colours.
    titles : str or list of str, optional
        One title per subplot.
    cmap : str, optional
        Matplotlib colormap name for float values (default ``"viridis"``); for labels it replaces
        the categorical palette.
    clim : (2,) float, optional
        Range of the float colormap, shared by the whole gallery (default: min and max over it).
    ncols : int, optional
        Subplots per row (default ``min(n, 4)``).
    window_size : (2,) int, optional
        Size ``(width, height)`` in pixels of the whole picture (default 300 x 420 per subplot).
    camera : {"front", "3/4", "side", "back"} or (3,) float
        Direction from the scene centre to the camera, Y up. "front" looks from +Z.
    opacity : float, optional
        Mesh opacity; default 1, or 0.35 in subplots that also have points, so inner points show.
    point_size : float
        Point size in pixels.
    backend : {"auto", "interactive", "static", "matplotlib"}, optional
        Overrides ``ZPT_PLOT_BACKEND`` for this call (see :func:`resolve_backend`).
    filename : path, optional
        Also write the picture to this PNG file.
    return_image : bool
        Return the picture.

    Returns
    -------
    (H, W, 3) uint8 array if ``return_image`` (H, W from ``window_size``), else None (so a call
    that ends a notebook cell does not print an array). The picture is displayed in IPython.
    """
    single = (hasattr(meshes, "vertices") or hasattr(meshes, "regular_faces") or meshes is None
              or (isinstance(meshes, tuple) and len(meshes) == 2 and hasattr(meshes[0], "shape")))
    mesh_list = [meshes] if single else list(meshes)
    n = len(mesh_list)
    if n == 0:
        raise ValueError("no meshes to show")
    items = []
    for i, (m, s, p) in enumerate(zip(mesh_list, _per_item(scalars, n, "scalars"),
                                      _per_item(points, n, "points"))):
        if m is None and p is None:
            raise ValueError(f"mesh {i}: None needs points to show")
        v, f = _as_mesh(m, i)
        if s is not None:
            s = _numpy(s)
            if s.ndim != 1 or len(s) not in (len(v), len(f)):
                raise ValueError(f"scalars {i}: expected shape ({len(v)},) per vertex or "
                                 f"({len(f)},) per face, got {s.shape}")
        items.append(dict(v=v, f=f, s=s, p=None if p is None else _as_points(p, i)))
    titles = [titles] if isinstance(titles, str) else list(titles or [""] * n)
    if len(titles) != n:
        raise ValueError(f"{len(titles)} titles for {n} meshes")

    # Float values of the whole gallery share one colour range, so subplots compare.
    floats = [a for it in items for a in (it["s"], it["p"] and it["p"][1])
              if a is not None and a.ndim == 1 and not _is_categorical(a)]
    if clim is None and floats:
        allv = np.concatenate([a.astype(np.float64).ravel() for a in floats])
        allv = allv[np.isfinite(allv)]
        clim = (float(allv.min()), float(allv.max())) if allv.size else (0.0, 1.0)
    cmap_f = cmap or "viridis"
    for it in items:
        it["rgb"] = _colours(it["s"], cmap, cmap_f, clim)
        if it["p"] is not None:
            xyz, val = it["p"]
            it["prgb"] = (val.astype(np.uint8) if val is not None and val.ndim == 2
                          else _colours(val, cmap, cmap_f, clim))
        it["alpha"] = opacity if opacity is not None else (0.35 if it["p"] is not None else 1.0)

    ncols = max(1, min(ncols or min(n, 4), n))
    nrows = -(-n // ncols)
    width, height = window_size or (300 * ncols, 420 * nrows)
    direction = np.asarray(_CAMERAS[camera] if isinstance(camera, str) and camera in _CAMERAS
                           else camera if not isinstance(camera, str) else [np.nan], float)
    if direction.shape != (3,) or not np.isfinite(direction).all() or not direction.any():
        raise ValueError(f"camera must be one of {list(_CAMERAS)} or a 3-vector, got {camera!r}")
    direction = direction / np.linalg.norm(direction)
    allpts = np.concatenate([np.vstack([it["v"]] + ([it["p"][0]] if it["p"] else [])) for it in items])
    bounds = np.array([allpts.min(0), allpts.max(0)])

    kind = resolve_backend(backend)
    args = (items, titles, nrows, ncols, (int(width), int(height)), direction, bounds, clim,
            cmap_f, point_size)
    if kind == "matplotlib":
        img = _render_matplotlib(*args)
    else:
        plotter = _build_plotter(*args, interactive=kind == "interactive")
        img = plotter.screenshot(return_img=True) if (kind == "static" or return_image
                                                     or filename) else None
        if kind == "interactive":
            plotter.show(jupyter_backend="trame")
        else:
            plotter.close()
    if img is not None:
        img = np.ascontiguousarray(img[..., :3], dtype=np.uint8)
    if filename is not None:
        import matplotlib.image

        matplotlib.image.imsave(filename, img, format="png")
    if kind != "interactive" and _in_ipython():
        from IPython.display import Image, display

        buf = io.BytesIO()
        import matplotlib.image

        matplotlib.image.imsave(buf, img, format="png")
        display(Image(data=buf.getvalue(), format="png", width=width))
    return img if return_image else None


def _in_ipython() -> bool:
    try:
        from IPython import get_ipython
    except ImportError:
        return False
    return get_ipython() is not None


def _colours(values, cmap, cmap_f, clim) -> np.ndarray | None:
    if values is None:
        return None
    return label_colours(values, cmap) if _is_categorical(values) else _continuous_colours(values, cmap_f, clim)


# --------------------------------------------------------------------------------------------
# Renderers
# --------------------------------------------------------------------------------------------

def _build_plotter(items, titles, nrows, ncols, size, direction, bounds, clim, cmap, point_size,
                   interactive):
    import pyvista as pv

    plotter = pv.Plotter(shape=(nrows, ncols), window_size=list(size), border=False,
                         off_screen=not interactive, notebook=interactive)
    plotter.set_background("white")
    centre, distance, up = _fit_camera(bounds, direction, (size[0] / ncols) / (size[1] / nrows))
    for k, (it, title) in enumerate(zip(items, titles)):
        plotter.subplot(k // ncols, k % ncols)
        if len(it["f"]):
            mesh = pv.PolyData.from_regular_faces(it["v"], it["f"])
            kw: dict[str, Any] = dict(color=tuple(_MESH_RGB / 255), smooth_shading=True,
                                      opacity=it["alpha"], specular=0.2)
            s = it["s"]
            if s is not None and not _is_categorical(s):
                # Native float scalars keep VTK's colour interpolation and give a colour bar.
                kw.update(scalars=s.astype(np.float64), cmap=cmap, clim=clim, nan_color="lightgrey",
                          preference="point" if len(s) == len(it["v"]) else "cell",
                          scalar_bar_args=dict(title="", color="black", vertical=False,
                                               height=0.06, position_y=0.02))
            elif s is not None:
                kw.update(scalars=it["rgb"], rgb=True,
                          preference="point" if len(s) == len(it["v"]) else "cell")
            plotter.add_mesh(mesh, **kw)
        if it["p"] is not None:
            pkw: dict[str, Any] = dict(point_size=point_size, render_points_as_spheres=True)
            if it["prgb"] is not None:
                pkw.update(scalars=it["prgb"], rgb=True)
            else:
                pkw.update(color=tuple(_POINT_RGB / 255))
            plotter.add_points(pv.PolyData(it["p"][0]), **pkw)
        if title:
            plotter.add_text(title, position="upper_edge", font_size=10, color="black")
        # Same camera for every subplot: meshes in the canonical frame keep their relative size.
        cam = plotter.renderer.camera
        cam.focal_point = centre
        cam.position = centre + direction * distance
        cam.up = up
        plotter.renderer.reset_camera_clipping_range()
    if interactive and len(items) > 1:
        plotter.link_views()
    return plotter


def _fit_camera(bounds, direction, aspect, view_angle=30.0, margin=1.08):
    """Centre, distance and up vector of a perspective camera along ``direction`` that frames the
    box ``bounds`` (2, 3) tightly in a viewport of width / height ``aspect``."""
    centre = bounds.mean(0)
    up = np.array([0.0, 1.0, 0.0]) if abs(direction[1]) < 0.99 else np.array([0.0, 0.0, -1.0])
    right = np.cross(up, direction)
    right /= np.linalg.norm(right)
    up = np.cross(direction, right)
    corners = np.array([[bounds[i, 0], bounds[j, 1], bounds[k, 2]]
                        for i in (0, 1) for j in (0, 1) for k in (0, 1)]) - centre
    ty = math.tan(math.radians(view_angle) / 2)  # VTK's view angle is the vertical one
    tx = ty * aspect
    # A corner at depth z (towards the camera) fits if |x| <= (d - z) tx and |y| <= (d - z) ty.
    d = corners @ direction + np.maximum(np.abs(corners @ right) / tx, np.abs(corners @ up) / ty)
    return centre, max(float(d.max()) * margin, 1e-3), tuple(up)


def _decimate(v: np.ndarray, f: np.ndarray, max_faces: int):
    """Vertex clustering on a grid, coarsened until at most ~``max_faces`` faces remain.

    Returns new vertices, faces, and the index of the original face each kept face comes from, so
    per-face colours carry over without resampling.
    """
    keep = np.arange(len(f))
    if len(f) <= max_faces:
        return v, f, keep
    lo = v.min(0)
    extent = float((v.max(0) - lo).max()) or 1.0
    res = int(2.0 * math.sqrt(max_faces))
    for _ in range(8):
        cell = np.floor((v - lo) / extent * (res - 1e-9)).astype(np.int64)
        key = (cell[:, 0] * (res + 1) + cell[:, 1]) * (res + 1) + cell[:, 2]
        _, inv = np.unique(key, return_inverse=True)
        ff = inv[f]
        ok = np.flatnonzero((ff[:, 0] != ff[:, 1]) & (ff[:, 1] != ff[:, 2]) & (ff[:, 0] != ff[:, 2]))
        srt = np.sort(ff[ok], axis=1)
        m = int(inv.max()) + 1
        _, first = np.unique((srt[:, 0] * m + srt[:, 1]) * m + srt[:, 2], return_index=True)
        keep = ok[np.sort(first)]
        if len(keep) <= 1.15 * max_faces or res < 8:
            break
        res = max(4, int(res * math.sqrt(max_faces / len(keep)) * 0.97))
    counts = np.bincount(inv).astype(np.float64)[:, None]
    nv = np.stack([np.bincount(inv, v[:, j]) for j in range(3)], 1) / counts
    return nv, ff[keep], keep


def _render_matplotlib(items, titles, nrows, ncols, size, direction, bounds, clim, cmap, point_size):
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    dpi = 100
    # Figure + Agg canvas, not pyplot: no global state and no second copy shown by the inline backend.
    fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi, facecolor="white")
    FigureCanvasAgg(fig)
    fig.subplots_adjust(0, 0, 1, 1, wspace=0, hspace=0)
    elev = math.degrees(math.asin(float(np.clip(direction[1], -1, 1))))
    azim = math.degrees(math.atan2(direction[0], direction[2]))  # with vertical_axis="y", 0 = from +Z
    light = direction + np.array([-0.3, 0.5, 0.0])  # from the camera, a bit up-left: shape reads
    light /= np.linalg.norm(light)
    centre, half = bounds.mean(0), float((bounds[1] - bounds[0]).max()) / 2 or 1.0
    budget = max(1500, _MPL_FACE_BUDGET // len(items))
    axes = []
    for k, (it, title) in enumerate(zip(items, titles)):
        ax = fig.add_subplot(nrows, ncols, k + 1, projection="3d")
        axes.append(ax)
        ax.set_proj_type("ortho")
        ax.view_init(elev=elev, azim=azim, roll=0, vertical_axis="y")
        if len(it["f"]):
            v, f, s, rgb = it["v"], it["f"], it["s"], it["rgb"]
            if rgb is None:
                face_rgb = np.broadcast_to(_MESH_RGB, (len(f), 3)).astype(np.float64)
            elif len(s) == len(v):
                face_rgb = rgb[f].astype(np.float64).mean(1)
            else:
                face_rgb = rgb.astype(np.float64)
            v, f, kept = _decimate(v, f, budget)
            tri = v[f]
            nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            nrm /= np.linalg.norm(nrm, axis=1, keepdims=True) + 1e-12
            shade = 0.35 + 0.65 * np.abs(nrm @ light)  # abs: face orientation may be inconsistent
            fc = np.concatenate([face_rgb[kept] / 255 * shade[:, None],
                                 np.full((len(f), 1), it["alpha"])], 1)
            ax.add_collection3d(Poly3DCollection(tri, facecolors=fc, edgecolors=fc,
                                                 linewidths=0.2))
        if it["p"] is not None:
            xyz = it["p"][0]
            c = (it["prgb"] / 255) if it["prgb"] is not None else _POINT_RGB / 255
            ax.scatter(xyz[:, 0], xyz[:, 1], xyz[:, 2], c=c, s=point_size ** 2 / 4,
                       depthshade=False, linewidths=0)
        for setlim, j in ((ax.set_xlim, 0), (ax.set_ylim, 1), (ax.set_zlim, 2)):
            setlim(centre[j] - half, centre[j] + half)
        ax.set_box_aspect((1, 1, 1), zoom=1.35)
        ax.set_axis_off()
        if title:
            ax.set_title(title, fontsize=10, y=0.95)
    if clim is not None and any(it["s"] is not None and not _is_categorical(it["s"]) for it in items):
        sm = matplotlib.cm.ScalarMappable(matplotlib.colors.Normalize(*clim), cmap)
        cax = fig.add_axes((0.25, 0.03, 0.5, 0.02))
        fig.colorbar(sm, cax=cax, orientation="horizontal")
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
