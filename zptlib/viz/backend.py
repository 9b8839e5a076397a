"""What the plots draw with: an off-screen OpenGL probe (:func:`gl_window`) and the backend choice
(:func:`resolve_backend`: interactive in a Jupyter kernel, a static PNG under CI, matplotlib without GL)."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys


BACKENDS = ("auto", "interactive", "static", "matplotlib")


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
        out = subprocess.run(
            [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=timeout
        ).stdout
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


def in_jupyter_kernel() -> bool:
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
        raise ValueError(
            f"plot backend must be one of {BACKENDS}, got {choice!r} (backend argument or ZPT_PLOT_BACKEND)"
        )
    ci = os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")
    if choice == "auto":
        choice = "interactive" if in_jupyter_kernel() and not ci else "static"
    if choice == "interactive" and not in_jupyter_kernel():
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
