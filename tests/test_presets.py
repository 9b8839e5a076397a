"""Tests of zptlib/core/presets.py: every entry point honours the preset, unknown names are clear errors."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import fields

import pytest

from zptlib import REPO_ROOT
from zptlib.core import presets
from zptlib.models.pose_prior import PosePriorConfig
from zptlib.models.pose_prior import config as pose_prior_config
from zptlib.train.train_shape import TrainConfig, train_config


def test_preset_name_reads_argument_then_environment(monkeypatch):
    monkeypatch.delenv("ZPT_PRESET", raising=False)
    assert presets.preset_name() == "fast"
    monkeypatch.setenv("ZPT_PRESET", "full")
    assert presets.preset_name() == "full" and presets.preset_name("fast") == "fast"
    assert presets.data_preset().n_humans == 40
    assert train_config().steps == 12000 and pose_prior_config().steps == PosePriorConfig().steps


@pytest.mark.parametrize("bad", ["medium", "FAST", ""])
def test_unknown_preset_is_a_clear_error(monkeypatch, bad):
    if bad:
        with pytest.raises(ValueError, match="unknown preset"):
            presets.preset_name(bad)
    monkeypatch.setenv("ZPT_PRESET", bad or "tiny")
    with pytest.raises(ValueError, match="unknown preset"):
        presets.preset_name()
    with pytest.raises(ValueError, match="unknown preset"):
        presets.data_preset()


def test_overrides_name_real_fields_and_differ_between_presets():
    for trainer, cls in (("shape", TrainConfig), ("pose_prior", PosePriorConfig)):
        names = {f.name for f in fields(cls)}
        for preset in presets.PRESETS:
            assert set(presets.train_overrides(trainer, preset)) <= names
        fast = (train_config if trainer == "shape" else pose_prior_config)("fast")
        full = (train_config if trainer == "shape" else pose_prior_config)("full")
        assert fast.steps < full.steps
    with pytest.raises(ValueError, match="unknown trainer"):
        presets.train_overrides("quadruped")
    assert (
        presets.eval_preset("fast").pose_fit_frame_step > presets.eval_preset("full").pose_fit_frame_step == 1
    )


@pytest.mark.parametrize(
    "module",
    [
        "data_gen.build",
        "zptlib.evaluation.reproduce",
        "zptlib.train.train_shape",
        "zptlib.train.train_pose_prior",
    ],
)
@pytest.mark.slow
def test_every_entry_point_rejects_an_unknown_preset(module):
    # Both ways of choosing: the flag is checked by argparse, the variable by preset_name.
    args = [sys.executable, "-m", module] + (["all"] if module == "data_gen.build" else [])
    flag = subprocess.run(args + ["--preset", "medium"], cwd=REPO_ROOT, capture_output=True, text=True)
    assert flag.returncode != 0 and "medium" in flag.stderr
    env = {"ZPT_PRESET": "medium", "PATH": "/usr/bin:/bin"}
    var = subprocess.run(args, cwd=REPO_ROOT, capture_output=True, text=True, env=env)
    assert var.returncode != 0 and "unknown preset 'medium'" in var.stderr
