"""Shared fixtures: Anny bodies are built once per test session."""

import os

import pytest

os.environ.setdefault("WARP_LOG_LEVEL", "error")


@pytest.fixture(scope="session", autouse=True)
def private_body_cache(tmp_path_factory):
    """The average human cached in a fresh directory per session (``$ZPT_CACHE_DIR``), never the user's;
    the subprocesses of the CLI and batch tests inherit it, so they read the session's body."""
    mp = pytest.MonkeyPatch()
    mp.setenv("ZPT_CACHE_DIR", str(tmp_path_factory.mktemp("zpt-body-cache")))
    yield
    mp.undo()


@pytest.fixture(scope="session")
def avatar():
    """The fixed average human (source avatar), canonical frame, T-pose."""
    from zptlib.core.body import average_human

    return average_human()


@pytest.fixture(scope="session")
def humans():
    """Three sampled training humans."""
    from data_gen.humans import sample_humans

    return sample_humans(3, seed=123)


@pytest.fixture(scope="session")
def prior():
    """The committed pose prior (checkpoints/pose_prior.pt)."""
    from zptlib.models.pose_prior import load_pose_prior

    return load_pose_prior()


@pytest.fixture(scope="module")
def private_shape_cache(tmp_path_factory):
    """Shape codes cached in a fresh directory per test module (``$ZPT_CACHE``), never the user's."""
    mp = pytest.MonkeyPatch()
    mp.setenv("ZPT_CACHE", str(tmp_path_factory.mktemp("zpt-cache")))
    yield
    mp.undo()
