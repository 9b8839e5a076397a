"""Where a remote JupyterLab reaches the interactive widget: directly, or through the Jupyter server's
proxy (:func:`widget_route`, ``ZPT_JUPYTER_PROXY``; ``docs/remote_lab.md``)."""

from __future__ import annotations

import importlib.util
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping


#: Values of ``ZPT_JUPYTER_PROXY`` (case-insensitive): auto-detect, through the Jupyter server, localhost.
PROXY_CHOICES = ("auto", "1", "true", "yes", "on", "0", "false", "no", "off")


@dataclass(frozen=True)
class WidgetRoute:
    """How the browser reaches the interactive widget's trame server (see :func:`widget_route`).

    Attributes
    ----------
    mode : {"proxy", "extension", "local"}
        ``"proxy"``: through ``jupyter-server-proxy`` on the Jupyter server, at
        ``<prefix><port>/index.html``; ``"extension"``: through trame's own Jupyter extension
        (``trame_jupyter_extension``, its websocket rides on the kernel's connection);
        ``"local"``: ``http://localhost:<port>/`` directly, which needs the browser on this machine.
    prefix : str or None
        URL path of the proxy, ending in ``/``, e.g. ``"/proxy/"`` or ``"/user/alice/proxy/"``;
        None unless ``mode == "proxy"``.
    reason : str
        Why this route was chosen, for messages.
    """

    mode: str
    prefix: str | None
    reason: str

    def show_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of pyvista's trame ``show`` (``jupyter_kwargs``) that take this route.

        All three switches are given explicitly, so that pyvista's own guess from the environment
        (made once, when pyvista is imported) cannot override the route.
        """
        return dict(
            server_proxy_enabled=self.mode == "proxy",
            server_proxy_prefix=self.prefix,
            jupyter_extension_enabled=self.mode == "extension",
        )


def _jupyter_server_info(environ: Mapping[str, str]) -> dict | None:
    """The info file (``jpserver-<pid>.json``) of the Jupyter server that started this kernel, or None.

    A kernel started by a Jupyter server gets the server's pid in ``JPY_PARENT_PID``, and a running
    server describes itself (``base_url``, ``port``, ...) in its runtime directory.
    """
    pid = environ.get("JPY_PARENT_PID", "").strip()
    if not pid.isdigit():
        return None
    runtime = environ.get("JUPYTER_RUNTIME_DIR")
    if not runtime:
        try:
            from jupyter_core.paths import jupyter_runtime_dir
        except ImportError:
            return None
        runtime = jupyter_runtime_dir()
    try:
        info = json.loads((Path(runtime) / f"jpserver-{pid}.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return info if isinstance(info, dict) and str(info.get("pid")) == pid else None


def _url_dir(path: str) -> str:
    # An absolute URL path ending in exactly one "/": "user/a" -> "/user/a/", "" -> "/".
    return "/" + "/".join(p for p in path.split("/") if p) + "/" if path.strip("/") else "/"


def widget_route(
    environ: Mapping[str, str] | None = None, proxy_installed: bool | None = None
) -> WidgetRoute:
    """Choose how the browser reaches the interactive widget: through the Jupyter server or localhost.

    ``ZPT_JUPYTER_PROXY`` decides: ``0`` (or ``false``/``no``/``off``) is the localhost iframe, ``1``
    (or ``true``/``yes``/``on``) is ``jupyter-server-proxy``, ``auto`` (default) picks, in order:

    1. ``"extension"`` if trame's Jupyter extension is active in this kernel (its front end sets
       ``TRAME_JUPYTER_WWW``);
    2. ``"proxy"`` under JupyterHub (``JUPYTERHUB_SERVICE_PREFIX``), or when a Jupyter server
       started this kernel (its ``jpserver-<JPY_PARENT_PID>.json`` exists) and
       ``jupyter_server_proxy`` is installed, which covers ``make lab`` locally, over an ssh
       tunnel and in a container;
    3. ``"local"`` otherwise (e.g. a kernel run by nbclient or an editor, with no Jupyter server).

    The proxy prefix is ``PYVISTA_TRAME_SERVER_PROXY_PREFIX`` if set (pyvista's own setting, taken
    as is), else the server's base URL (``JUPYTERHUB_SERVICE_PREFIX``, else the ``base_url`` of the
    server that started the kernel, else ``/``) followed by ``proxy/``.

    Parameters
    ----------
    environ : mapping, optional
        Environment variables to decide from (default ``os.environ``); nothing is modified.
    proxy_installed : bool, optional
        Whether ``jupyter_server_proxy`` is importable (default: looked up).

    Returns
    -------
    WidgetRoute

    Raises
    ------
    ValueError
        If ``ZPT_JUPYTER_PROXY`` is not one of :data:`PROXY_CHOICES`.
    """
    env = os.environ if environ is None else environ
    choice = (env.get("ZPT_JUPYTER_PROXY") or "auto").strip().lower()
    if choice not in PROXY_CHOICES:
        raise ValueError(
            f"ZPT_JUPYTER_PROXY must be auto, 1 (through the Jupyter server) or 0 (localhost), got {choice!r}"
        )
    if choice in ("0", "false", "no", "off"):
        return WidgetRoute("local", None, "ZPT_JUPYTER_PROXY=0")
    hub = env.get("JUPYTERHUB_SERVICE_PREFIX", "").strip()
    server = None if hub else _jupyter_server_info(env)
    if choice == "auto":
        if env.get("TRAME_JUPYTER_WWW"):
            return WidgetRoute("extension", None, "trame's Jupyter extension is active in this kernel")
        if proxy_installed is None:
            proxy_installed = importlib.util.find_spec("jupyter_server_proxy") is not None
        if hub:
            reason = "JupyterHub (JUPYTERHUB_SERVICE_PREFIX)"
        elif server is not None and proxy_installed:
            reason = f"kernel of the Jupyter server on port {server.get('port')} with jupyter-server-proxy"
        else:
            why = "no Jupyter server started this kernel" if server is None else "no jupyter-server-proxy"
            return WidgetRoute("local", None, why)
    else:
        reason = "ZPT_JUPYTER_PROXY=1"
    prefix = env.get("PYVISTA_TRAME_SERVER_PROXY_PREFIX", "").strip()
    if not prefix:
        base = hub or str((server or {}).get("base_url") or "/")
        prefix = _url_dir(base) + "proxy/"
    elif not prefix.endswith("/"):
        prefix += "/"  # pyvista appends "<port>/index.html" to it
    return WidgetRoute("proxy", prefix, reason)
