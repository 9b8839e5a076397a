"""requirements.txt and environment.yml must list the same pins."""

import re

from zptlib import REPO_ROOT


def _pins(text: str) -> dict[str, str]:
    out = {}
    for line in text.splitlines():
        m = re.match(r"^\s*(?:-\s+)?([A-Za-z0-9_.\-]+)==([^\s#]+)", line)
        if m:
            out[m.group(1).lower().replace("_", "-")] = m.group(2)
    return out


def test_environment_yml_mirrors_requirements():
    req = _pins((REPO_ROOT / "requirements.txt").read_text())
    env = _pins((REPO_ROOT / "environment.yml").read_text())
    assert req, "no pins found in requirements.txt"
    assert req == env


def test_torch_pinned_to_cpu_wheel():
    req = _pins((REPO_ROOT / "requirements.txt").read_text())
    assert req["torch"] == "2.13.0"
    # The installed torch is that pin and a CPU build (a CUDA build is several GB and not wanted).
    import torch

    assert torch.__version__.split("+")[0] == req["torch"]
    assert torch.version.cuda is None, f"torch {torch.__version__} is a CUDA build"


def test_ruff_is_pinned_and_installed():
    import importlib.metadata

    req = _pins((REPO_ROOT / "requirements.txt").read_text())
    assert importlib.metadata.version("ruff") == req["ruff"]
