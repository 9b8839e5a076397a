"""The single 3D plot helper of the kit: a gallery of triangle meshes, optional points and scalars.

Every 3D figure of the kit goes through :func:`show_meshes`. What it draws with depends on where it
runs (:func:`resolve_backend`):

- ``"interactive"``: a trame widget (pyvista's ``trame`` jupyter backend, needs ``trame-pyvista``)
  in a Jupyter kernel that is not CI and has a working OpenGL;
- ``"static"``: a PNG rendered off-screen by VTK, displayed as an image output;
- ``"matplotlib"``: the same picture drawn by mplot3d (decimated mesh, same colours), used when no
  OpenGL works, so that no notebook fails for lack of a GL driver.

``ZPT_PLOT_BACKEND`` (``auto`` | ``interactive`` | ``static`` | ``matplotlib``) or the ``backend``
argument overrides the choice; ``auto`` is interactive in a Jupyter kernel, static under CI (``CI``
set) or outside a kernel.

Canonical frame (:mod:`zptlib.frame`): metres, Y up, the character faces +Z, so ``camera="front"``
looks from +Z towards -Z with Y up, and the character's left hand (+X) is on the picture's right.
"""

from __future__ import annotations

import importlib.util
import io
import math
import os
import subprocess
import sys
from typing import Any, Sequence

import numpy as np

__all__ = ["show_meshes", "label_colours", "gl_window", "resolve_backend", "PALETTE", "BACKENDS"]

BACKENDS = ("auto", "interactive", "static", "matplotlib")

#: Categorical colours, ``(20, 3) uint8``: tab20 with its dark shades first, so labels 0-9 get the
#: ten well separated tab10 hues and only labels 10-19 the lighter variants.
PALETTE = np.array(
    [[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189],
     [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207],
     [174, 199, 232], [255, 187, 120], [152, 223, 138], [255, 152, 150], [197, 176, 213],
     [196, 156, 148], [247, 182, 210], [199, 199, 199], [219, 219, 141], [158, 218, 229]],
    dtype=np.uint8,
)
_MESH_RGB = np.array([190, 197, 210], dtype=np.uint8)  # neutral blue-grey: reads as "no values"
_POINT_RGB = np.array([40, 40, 40], dtype=np.uint8)
_NAN_RGB = np.array([160, 160, 160], dtype=np.uint8)  # negative labels and NaN values
_CAMERAS = {
    "front": (0.0, 0.0, 1.0),
    "back": (0.0, 0.0, -1.0),
    "side": (1.0, 0.0, 0.0),  # from the character's left
    "3/4": (math.sin(math.radians(40)), 0.3, math.cos(math.radians(40))),
}
_MPL_FACE_BUDGET = 16000  # faces drawn by mplot3d over a whole gallery: about a second
_gl_cache: list[str | None] = []  # empty until probed; then [window class] or [None]
_noticed: set[str] = set()


def _notice(msg: str) -> None:
    # On stderr and once per process, so that stdout of a notebook is the same with and without GL.
    if msg not in _noticed:
        _noticed.add(msg)
        print(f"zptlib.viz: {msg}", file=sys.stderr)


_PROBE = """
import vtkmodules.vtkRenderingOpenGL2, vtkmodules.vtkRenderingCore as rc, vtkmodules.vtkFiltersSources as fs
from vtkmodules.util.numpy_support import vtk_to_numpy
w = rc.vtkRenderWindow(); w.SetOffScreenRendering(1); w.SetSize(48, 48)
r = rc.vtkRenderer(); r.SetBackground(1, 1, 1); w.AddRenderer(r)
src = fs.vtkSphereSource(); m = rc.vtkPolyDataMapper(); m.SetInputConnection(src.GetOutputPort())
a = rc.vtkActor(); a.SetMapper(m); a.GetProperty().SetColor(0.8, 0.2, 0.2); r.AddActor(a)
w.Render()
f = rc.vtkWindowToImageFilter(); f.SetInput(w); f.Update()
print("ZPT_GL", w.GetClassName(), float(vtk_to_numpy(f.GetOutput().GetPointData().GetScalars()).std()))
"""


def _probe(window: str | None, timeout: float = 60.0) -> str | None:
    """Render a sphere in a child process with ``VTK_DEFAULT_OPENGL_WINDOW=window`` (None: VTK's
    own choice); return the render window class if the picture is not blank."""
    env = {k: v for k, v in os.environ.items() if k != "VTK_DEFAULT_OPENGL_WINDOW"}
    if window:
        env["VTK_DEFAULT_OPENGL_WINDOW"] = window
    try:
        # A child process: without a usable driver VTK segfaults, which would kill the kernel.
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
    """Find, once per process, a VTK render window class that renders off-screen here.

    Tries, each in a child process (about 0.5 s): the user's ``VTK_DEFAULT_OPENGL_WINDOW``, VTK's
    native window (if there is a display, or not on Linux), then EGL and OSMesa. The first one that
    renders a non-blank sphere is exported in ``VTK_DEFAULT_OPENGL_WINDOW`` for this process.

    Returns
    -------
    str or None
        E.g. ``"vtkEGLRenderWindow"``; None if no OpenGL works.
    """
    if not _gl_cache:
        linux = sys.platform.startswith("linux")
        display = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
        candidates = [os.environ.get("VTK_DEFAULT_OPENGL_WINDOW") or None]
        if display or not linux:
            candidates.append("")
        if linux:
            # Without a display VTK's default tries X, then OSMesa, and segfaults if both are absent.
            candidates += ["vtkEGLRenderWindow", "vtkOSOpenGLRenderWindow"]
        found = None
        for cand in dict.fromkeys(c for c in candidates if c is not None):
            found = _probe(cand or None)
            if found:
                os.environ.pop("VTK_DEFAULT_OPENGL_WINDOW", None)
                if cand:
                    os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = cand
                break
        _gl_cache.append(found)
    return _gl_cache[0]


def _in_jupyter_kernel() -> bool:
    try:
        from IPython import get_ipython
    except ImportError:
        return False
    ip = get_ipython()
    return ip is not None and "IPKernelApp" in getattr(ip, "config", {})


def resolve_backend(backend: str | None = None) -> str:
    """The backend a plot will use here: ``"interactive"``, ``"static"`` or ``"matplotlib"``.

    Parameters
    ----------
    backend : str, optional
        One of :data:`BACKENDS`; None reads ``ZPT_PLOT_BACKEND`` (default ``"auto"``). A backend
        that cannot work here degrades (interactive -> static -> matplotlib) with a one-off notice.
    """
    choice = (backend or os.environ.get("ZPT_PLOT_BACKEND") or "auto").strip().lower()
    if choice not in BACKENDS:
        raise ValueError(f"plot backend must be one of {BACKENDS}, got {choice!r} "
                         "(backend argument or ZPT_PLOT_BACKEND)")
    ci = os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")
    if choice == "auto":
        choice = "interactive" if _in_jupyter_kernel() and not ci else "static"
    if choice == "interactive" and not _in_jupyter_kernel():
        _notice("interactive plots need a Jupyter kernel; rendering static images instead.")
        choice = "static"
    if choice == "interactive" and importlib.util.find_spec("trame_pyvista") is None:
        # pyvista >= 0.49 keeps its trame backend in this package; without it pyvista itself would
        # warn and fall back to a PIL image.
        _notice("interactive plots need the trame-pyvista package; rendering static images instead.")
        choice = "static"
    if choice != "matplotlib" and gl_window() is None:
        _notice("no working OpenGL (tried EGL and OSMesa); drawing with matplotlib instead.")
        choice = "matplotlib"
    return choice


def _numpy(x: Any) -> np.ndarray:
    if hasattr(x, "detach"):  # a torch tensor, without importing torch
        x = x.detach().cpu().numpy()
    return np.asarray(x)


def _as_mesh(mesh: Any, i: int) -> tuple[np.ndarray, np.ndarray]:
    if mesh is None:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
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
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0 or not np.issubdtype(v.dtype, np.number):
        raise ValueError(f"mesh {i}: vertices must be a numeric (V, 3) array with V > 0, "
                         f"got shape {v.shape} dtype {v.dtype}")
    if not np.isfinite(v).all():
        raise ValueError(f"mesh {i}: {int((~np.isfinite(v)).any(1).sum())} vertices are NaN or inf")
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
    if xyz.ndim != 2 or xyz.shape[1] != 3 or not np.isfinite(xyz).all():
        raise ValueError(f"points {i}: expected a finite (P, 3) array, got shape {xyz.shape}")
    if values is not None:
        values = _numpy(values)
        if len(values) != len(xyz) or values.shape[1:] not in ((), (3,)):
            raise ValueError(f"points {i}: values must be ({len(xyz)},) or ({len(xyz)}, 3), "
                             f"got {values.shape}")
    return xyz, values


def _per_mesh(arg: Any, n: int, name: str) -> list:
    # A list holds one entry per mesh; anything else is the entry of a single mesh.
    if arg is None:
        return [None] * n
    if isinstance(arg, list):
        if len(arg) != n:
            raise ValueError(f"{name} has {len(arg)} entries for {n} meshes")
        return arg
    if n != 1:
        raise ValueError(f"{name} must be a list with one entry per mesh ({n} meshes)")
    return [arg]


def _is_labels(values: np.ndarray) -> bool:
    return values.dtype == bool or np.issubdtype(values.dtype, np.integer)


def label_colours(labels: Any, cmap: str | None = None) -> np.ndarray:
    """Colours of integer labels, the same in every plot: label ``k`` gets ``PALETTE[k % 20]``.

    Parameters
    ----------
    labels : (N,) int or bool array. Negative labels mean "unassigned" and are grey.
    cmap : str, optional
        Matplotlib colormap to use instead of :data:`PALETTE`, cut into ``max(labels) + 1`` colours.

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


def _colours(values, cmap, clim) -> np.ndarray | None:
    """(N,) labels or floats, or (N, 3) RGB -> (N, 3) uint8, or None for no values."""
    if values is None:
        return None
    if values.ndim == 2:
        return (values * 255 if values.dtype.kind == "f" else values).clip(0, 255).astype(np.uint8)
    if _is_labels(values):
        return label_colours(values, cmap)
    import matplotlib

    t = (values.astype(np.float64) - clim[0]) / ((clim[1] - clim[0]) or 1.0)
    rgb = (matplotlib.colormaps[cmap or "viridis"](np.clip(t, 0, 1))[:, :3] * 255).astype(np.uint8)
    rgb[~np.isfinite(values)] = _NAN_RGB
    return rgb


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
    """Plot one or more triangle meshes side by side, one per subplot, all with the same camera.

    Parameters
    ----------
    meshes : mesh or list of meshes
        A mesh is ``(vertices, faces)``, vertices ``(V, 3) float`` and faces ``(F, 3) int`` (numpy
        or torch); or an object with ``.vertices`` and ``.faces`` (e.g. ``trimesh.Trimesh``); or a
        ``pyvista.PolyData``; or None for a subplot with only points. A list makes a gallery.
    scalars : (V,) or (F,) array, or list of those / None, optional
        Per mesh, per-vertex or per-face values (per-vertex if V == F). Integer or bool values are
        labels coloured by :func:`label_colours` (20 distinct colours, negative = grey); float
        values are mapped through ``cmap`` over ``clim`` (NaN = grey), with a colour bar.
    points : (P, 3) array, or (xyz, values), or list of those / None, optional
        Per mesh, a point cloud ``(P, 3) float`` with optional values: ``(P,)`` labels or floats as
        for ``scalars`` (occupancy ``bool``: outside blue, inside orange), or ``(P, 3)`` RGB
        (uint8 0-255 or float 0-1).
    titles : str or list of str, optional
        One title per subplot.
    cmap : str, optional
        Matplotlib colormap name for floats (default ``"viridis"``); for labels it replaces
        :data:`PALETTE`.
    clim : (2,) float, optional
        Range of the float colours, shared by the gallery (default: min and max over it).
    ncols : int, optional
        Subplots per row (default ``min(n, 4)``).
    window_size : (2,) int, optional
        ``(width, height)`` of the whole picture in pixels (default 300 x 420 per subplot).
    camera : {"front", "3/4", "side", "back"} or (3,) float
        Direction from the scene centre to the camera, Y up. "front" looks from +Z.
    opacity : float, optional
        Mesh opacity; default 1, or 0.35 in subplots with points so that inner points show.
    point_size : float
        Point diameter in pixels.
    backend : {"auto", "interactive", "static", "matplotlib"}, optional
        Overrides ``ZPT_PLOT_BACKEND`` for this call (see :func:`resolve_backend`).
    filename : path, optional
        Also save the picture there as PNG.
    return_image : bool
        Return the picture.

    Returns
    -------
    (H, W, 3) uint8 array if ``return_image`` (``(W, H) = window_size``), else None, so that a
    call ending a notebook cell prints nothing. In a Jupyter kernel the plot is also displayed.
    """
    mesh_list = [meshes] if _is_single_mesh(meshes) else list(meshes)
    n = len(mesh_list)
    if n == 0:
        raise ValueError("no meshes to show")
    titles = [titles] if isinstance(titles, str) else list(titles or [""] * n)
    if len(titles) != n:
        raise ValueError(f"{len(titles)} titles for {n} meshes")
    items = []
    for i, (m, s, p) in enumerate(zip(mesh_list, _per_mesh(scalars, n, "scalars"),
                                      _per_mesh(points, n, "points"))):
        if m is None and p is None:
            raise ValueError(f"mesh {i} is None and has no points to show")
        v, f = _as_mesh(m, i)
        if s is not None:
            s = _numpy(s)
            if s.ndim != 1 or len(s) not in (len(v), len(f)):
                raise ValueError(f"scalars {i}: expected shape ({len(v)},) per vertex or "
                                 f"({len(f)},) per face, got {s.shape}")
        xyz, pval = _as_points(p, i) if p is not None else (None, None)
        items.append(dict(v=v, f=f, s=s, xyz=xyz, pval=pval,
                          alpha=opacity if opacity is not None else 0.35 if p is not None else 1.0))

    # One colour range for the whole gallery, so that subplots compare.
    floats = [a[np.isfinite(a)] for it in items for a in (it["s"], it["pval"])
              if a is not None and a.ndim == 1 and not _is_labels(a)]
    if clim is None and floats:
        allv = np.concatenate(floats)
        clim = (float(allv.min()), float(allv.max())) if allv.size else (0.0, 1.0)
    for it in items:
        it["rgb"], it["prgb"] = _colours(it["s"], cmap, clim), _colours(it["pval"], cmap, clim)

    if isinstance(camera, str):
        if camera not in _CAMERAS:
            raise ValueError(f"camera must be one of {list(_CAMERAS)} or a 3-vector, got {camera!r}")
        camera = _CAMERAS[camera]
    direction = np.array(camera, dtype=np.float64)  # a copy: normalised in place below
    if direction.shape != (3,) or not np.isfinite(direction).all() or not direction.any():
        raise ValueError(f"camera direction must be a non-zero finite 3-vector, got {camera!r}")
    direction /= np.linalg.norm(direction)
    ncols = max(1, min(ncols or 4, n))
    nrows = -(-n // ncols)
    size = tuple(int(x) for x in (window_size or (300 * ncols, 420 * nrows)))
    allpts = np.concatenate([it["v"] for it in items] + [it["xyz"] for it in items if it["xyz"] is not None])
    bounds = np.array([allpts.min(0), allpts.max(0)])

    kind = resolve_backend(backend)
    args = (items, titles, nrows, ncols, size, direction, bounds, clim, cmap or "viridis", point_size)
    img = None
    if kind == "matplotlib":
        img = _render_matplotlib(*args)
    else:
        plotter = _build_plotter(*args, interactive=kind == "interactive")
        if kind == "static" or return_image or filename is not None:
            img = np.ascontiguousarray(plotter.screenshot(return_img=True)[..., :3], dtype=np.uint8)
        if kind == "interactive":
            plotter.show(jupyter_backend="trame")
        else:
            plotter.close()
    if filename is not None or (kind != "interactive" and _in_jupyter_kernel()):
        import matplotlib.image

        buf = io.BytesIO()
        matplotlib.image.imsave(buf, img, format="png")
        if filename is not None:
            with open(filename, "wb") as fh:
                fh.write(buf.getvalue())
        if kind != "interactive" and _in_jupyter_kernel():
            from IPython.display import Image, display

            display(Image(data=buf.getvalue(), format="png", width=size[0]))
    return img if return_image else None


def _is_single_mesh(m: Any) -> bool:
    if m is None or hasattr(m, "vertices") or hasattr(m, "regular_faces"):
        return True
    if not (isinstance(m, tuple) and len(m) == 2):
        return False  # a list is always a gallery
    try:
        return np.ndim(_numpy(m[0])) == 2  # (vertices, faces) rather than two meshes
    except ValueError:  # ragged: m[0] is itself a (vertices, faces) pair
        return False


def _fit_camera(bounds, direction, aspect, view_angle=30.0, margin=1.12):
    """Centre, distance and up vector of a perspective camera along ``direction`` that frames the
    (2, 3) box ``bounds`` in a viewport of width / height ``aspect``."""
    centre = bounds.mean(0)
    up = np.array([0.0, 1.0, 0.0]) if abs(direction[1]) < 0.99 else np.array([0.0, 0.0, -1.0])
    right = np.cross(up, direction)
    right /= np.linalg.norm(right)
    up = np.cross(direction, right)
    corners = np.array([[bounds[i, 0], bounds[j, 1], bounds[k, 2]]
                        for i in (0, 1) for j in (0, 1) for k in (0, 1)]) - centre
    ty = math.tan(math.radians(view_angle) / 2)  # VTK's view angle is the vertical one
    # A corner at depth z towards the camera fits if |x| <= (d - z) ty aspect and |y| <= (d - z) ty.
    d = corners @ direction + np.maximum(np.abs(corners @ right) / (ty * aspect), np.abs(corners @ up) / ty)
    return centre, max(float(d.max()) * margin, 1e-3), tuple(up)


def _build_plotter(items, titles, nrows, ncols, size, direction, bounds, clim, cmap, point_size,
                   interactive):
    import pyvista as pv

    plotter = pv.Plotter(shape=(nrows, ncols), window_size=list(size), border=False,
                         off_screen=not interactive, notebook=interactive)
    plotter.set_background("white")
    centre, distance, up = _fit_camera(bounds, direction, (size[0] / ncols) / (size[1] / nrows))
    bar = True
    for k, (it, title) in enumerate(zip(items, titles)):
        plotter.subplot(k // ncols, k % ncols)
        if len(it["f"]):
            kw: dict[str, Any] = dict(color=tuple(_MESH_RGB / 255), smooth_shading=True,
                                      opacity=it["alpha"], specular=0.2, ambient=0.15)
            s = it["s"]
            if s is not None:
                kw["preference"] = "point" if len(s) == len(it["v"]) else "cell"
                if _is_labels(s):
                    kw.update(scalars=it["rgb"], rgb=True)
                else:
                    # Float values stay scalars: VTK interpolates them before colouring, and the
                    # gallery gets one colour bar (clim is shared), in the first subplot using it.
                    kw.update(scalars=s.astype(np.float64), cmap=cmap, clim=clim, nan_color="lightgrey",
                              show_scalar_bar=bar, scalar_bar_args=dict(
                                  title="", color="black", n_labels=3, fmt="%.3g", label_font_size=11,
                                  height=0.05, width=0.5, position_x=0.25, position_y=0.02))
                    bar = False
            plotter.add_mesh(pv.PolyData.from_regular_faces(it["v"], it["f"]), **kw)
        if it["xyz"] is not None:
            pkw: dict[str, Any] = dict(point_size=point_size, render_points_as_spheres=True)
            if it["prgb"] is not None:
                pkw.update(scalars=it["prgb"], rgb=True)
            else:
                pkw.update(color=tuple(_POINT_RGB / 255))
            plotter.add_points(pv.PolyData(it["xyz"]), **pkw)
        if title:
            plotter.add_text(title, position="upper_edge", font_size=10, color="black")
        # The same camera everywhere: meshes in the canonical frame keep their relative sizes.
        cam = plotter.renderer.camera
        cam.focal_point, cam.position, cam.up = centre, centre + direction * distance, up
        plotter.renderer.reset_camera_clipping_range()
    if interactive and len(items) > 1:
        plotter.link_views()
    return plotter


def _split_long(v: np.ndarray, f: np.ndarray, max_len: float, rounds: int = 6):
    """Bisect triangles along their longest edge until edges are shorter than ``max_len``.

    mplot3d's painter's algorithm sorts whole triangles by mean depth, so a long sliver (a cylinder
    side) would be drawn over what is in front of its ends. Returns vertices, faces and, per new
    face, the index of its original face.
    """
    parent = np.arange(len(f))
    for _ in range(rounds):
        edges = np.stack([np.linalg.norm(v[f[:, (j + 1) % 3]] - v[f[:, j]], axis=1) for j in range(3)], 1)
        j = edges.argmax(1)
        bad = np.flatnonzero(edges[np.arange(len(f)), j] > max_len)
        if len(bad) == 0:
            break
        # Rotate each bad face so that its longest edge is (a, b), then split it at the midpoint m.
        a, b, c = f[bad][np.arange(len(bad))[:, None], (j[bad, None] + np.arange(3)) % 3].T
        m = len(v) + np.arange(len(bad))
        v = np.concatenate([v, (v[a] + v[b]) / 2])
        f = np.concatenate([np.delete(f, bad, 0), np.c_[a, m, c], np.c_[m, b, c]])
        parent = np.concatenate([np.delete(parent, bad), parent[bad], parent[bad]])
    return v, f, parent


def _decimate(v: np.ndarray, f: np.ndarray, max_faces: int):
    """Vertex clustering on a grid, coarsened until about ``max_faces`` faces remain.

    Clustering keeps a subset of the faces, so per-face colours carry over by index. Returns
    vertices, faces, and per face the index of the original face.
    """
    lo = v.min(0)
    extent = float((v.max(0) - lo).max()) or 1.0
    v, f, parent = _split_long(v, f, extent / 25)
    if len(f) <= max_faces:
        return v, f, parent
    res = int(2.0 * math.sqrt(max_faces))
    for _ in range(8):
        cell = np.floor((v - lo) / extent * (res - 1e-9)).astype(np.int64)
        _, inv = np.unique((cell[:, 0] * (res + 1) + cell[:, 1]) * (res + 1) + cell[:, 2],
                           return_inverse=True)
        ff = inv[f]
        ok = np.flatnonzero((ff[:, 0] != ff[:, 1]) & (ff[:, 1] != ff[:, 2]) & (ff[:, 0] != ff[:, 2]))
        srt, m = np.sort(ff[ok], axis=1), int(inv.max()) + 1
        _, first = np.unique((srt[:, 0] * m + srt[:, 1]) * m + srt[:, 2], return_index=True)
        keep = ok[np.sort(first)]
        if len(keep) <= 1.15 * max_faces or res < 8:
            break
        res = max(4, int(res * math.sqrt(max_faces / len(keep)) * 0.97))
    nv = np.stack([np.bincount(inv, v[:, j]) for j in range(3)], 1) / np.bincount(inv)[:, None]
    return nv, ff[keep], parent[keep]


def _render_matplotlib(items, titles, nrows, ncols, size, direction, bounds, clim, cmap, point_size):
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d import proj3d
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    # Figure + Agg canvas, not pyplot: no global state, no second copy shown by the inline backend.
    fig = Figure(figsize=(size[0] / 100, size[1] / 100), dpi=100, facecolor="white")
    FigureCanvasAgg(fig)
    elev = math.degrees(math.asin(float(np.clip(direction[1], -1, 1))))
    azim = math.degrees(math.atan2(direction[0], direction[2]))  # vertical_axis="y": 0 is from +Z
    light = direction + np.array([-0.3, 0.5, 0.0])  # from the camera, a bit up-left
    light /= np.linalg.norm(light)
    centre = bounds.mean(0)
    half = np.maximum((bounds[1] - bounds[0]) / 2, 0.02 * float(np.ptp(bounds, 0).max()) + 1e-9)
    corners = centre + half * np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)])
    budget = max(1500, _MPL_FACE_BUDGET // len(items))
    cw, ch = size[0] / ncols, size[1] / nrows
    side = max(cw, ch)
    bar_at = next((k for k, it in enumerate(items) if it["s"] is not None and not _is_labels(it["s"])), None)
    for k, (it, title) in enumerate(zip(items, titles)):
        x0, y0 = (k % ncols) * cw, size[1] - (k // ncols + 1) * ch  # cell corner, from bottom left
        # mplot3d axes are square: take one as large as the cell's longer side, centred on the cell,
        # and fit the zoom below, to use the whole cell (invisible axes may overlap).
        ax = fig.add_axes(((x0 + (cw - side) / 2) / size[0], (y0 + (ch - side) / 2) / size[1],
                           side / size[0], side / size[1]), projection="3d")
        ax.patch.set_alpha(0)
        ax.set_proj_type("ortho")
        ax.view_init(elev=elev, azim=azim, roll=0, vertical_axis="y")
        if len(it["f"]):
            v, f, s, rgb = it["v"], it["f"], it["s"], it["rgb"]
            face_rgb = (np.broadcast_to(_MESH_RGB, (len(f), 3)) if rgb is None
                        else rgb[f].mean(1) if len(s) == len(v) else rgb).astype(np.float64)
            v, f, kept = _decimate(v, f, budget)
            tri = v[f]
            nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            nrm /= np.linalg.norm(nrm, axis=1, keepdims=True) + 1e-12
            shade = 0.35 + 0.65 * np.abs(nrm @ light)  # abs: face orientation may be inconsistent
            fc = np.c_[face_rgb[kept] / 255 * shade[:, None], np.full(len(f), it["alpha"])]
            # Edges in the face colour hide the hairline seams Agg leaves between polygons.
            ax.add_collection3d(Poly3DCollection(tri, facecolors=fc, edgecolors=fc, linewidths=0.2))
        if it["xyz"] is not None:
            c = it["prgb"] / 255 if it["prgb"] is not None else _POINT_RGB[None] / 255
            ax.scatter(*it["xyz"].T, c=c, s=point_size ** 2 / 2, depthshade=False, linewidths=0)
        ax.set_xlim(centre[0] - half[0], centre[0] + half[0])
        ax.set_ylim(centre[1] - half[1], centre[1] + half[1])
        ax.set_zlim(centre[2] - half[2], centre[2] + half[2])
        ax.set_axis_off()
        # A box proportional to the data ranges keeps one scale on all axes; project it (no drawing
        # needed) and zoom so that it fills the cell, leaving room for the title and colour bar.
        ax.set_box_aspect(tuple(half), zoom=1.0)
        ax.apply_aspect()
        px, py, _ = proj3d.proj_transform(*corners.T, ax.get_proj())
        ext = np.ptp(ax.transData.transform(np.c_[px, py]), axis=0) + 1e-9
        room_y = ch * (0.98 - (0.08 if title else 0.0) - (0.1 if k == bar_at else 0.0))
        ax.set_box_aspect(tuple(half), zoom=min(0.96 * cw / ext[0], room_y / ext[1]))
        if title:
            fig.text((x0 + cw / 2) / size[0], (y0 + ch - 4) / size[1], title, ha="center", va="top",
                     fontsize=11)
        if k == bar_at:
            cax = fig.add_axes(((x0 + 0.2 * cw) / size[0], (y0 + 0.05 * ch) / size[1],
                                0.6 * cw / size[0], 0.025 * ch / size[1]))
            cb = fig.colorbar(matplotlib.cm.ScalarMappable(matplotlib.colors.Normalize(*clim), cmap),
                              cax=cax, orientation="horizontal")
            cb.locator = matplotlib.ticker.MaxNLocator(3)
            cb.ax.tick_params(labelsize=8)
            cb.update_ticks()
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
