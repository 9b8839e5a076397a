"""Tests of zptlib/io/checkpoint.py: one layout, atomic writes, configs in and out, clear errors."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest
import torch

from zptlib import REPO_ROOT
from zptlib.io.checkpoint import REQUIRED_KEYS, config_from_dict, load_checkpoint, save_checkpoint


@dataclass(frozen=True)
class Inner:
    sizes: tuple[int, ...] = (1, 2)


@dataclass(frozen=True)
class Outer:
    lr: float = 1e-3
    bounds: tuple[float, float] = (0.5, 1.5)
    inner: Inner = field(default_factory=Inner)


def _save(path, **kw):
    args = dict(kind="toy", config=Outer(), state_dict={"w": torch.ones(2)}, data_manifest_hash="abc",
                command="python -m toy", final_losses={"loss": 0.5})  # fmt: skip
    args.update(kw)
    return save_checkpoint(path, **args)


def test_round_trip_keeps_config_and_entries(tmp_path):
    _save(tmp_path / "a" / "toy.pt", history=[1.0, 0.5], steps_done=3)
    ck = load_checkpoint(tmp_path / "a" / "toy.pt", "toy")
    assert set(REQUIRED_KEYS) <= set(ck) and ck["steps_done"] == 3 and ck["history"] == [1.0, 0.5]
    assert config_from_dict(Outer, ck["config"]) == Outer()  # lists become tuples, nested dataclasses rebuilt
    assert not (tmp_path / "a" / "toy.pt.tmp").exists()  # the atomic write renamed its temporary file


def test_errors_name_the_problem(tmp_path):
    with pytest.raises(FileNotFoundError, match="train one"):
        load_checkpoint(tmp_path / "missing.pt", "toy", hint="train one")
    _save(tmp_path / "toy.pt")
    with pytest.raises(ValueError, match="holds a 'toy' checkpoint, not 'shape'"):
        load_checkpoint(tmp_path / "toy.pt", "shape")
    torch.save({"config": {}}, tmp_path / "partial.pt")
    with pytest.raises(ValueError, match="missing"):
        load_checkpoint(tmp_path / "partial.pt", "toy")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a readable checkpoint"):
        load_checkpoint(tmp_path / "junk.pt", "toy")
    with pytest.raises(ValueError, match="no fields"):
        config_from_dict(Outer, {"lr": 1.0, "momentum": 0.9})


@pytest.mark.parametrize(
    "name, kind",
    [
        ("shape.pt", "shape"),
        ("shape_wo_inv.pt", "shape"),
        ("shape_humans_parts.pt", "shape"),
        ("pose_prior.pt", "pose_prior"),
        ("pose_prior_quadruped.pt", "pose_prior"),
        ("pose_transforms.pt", "pose_deform"),
        ("pose_transforms_humans.pt", "pose_deform"),
        ("pose_transforms_wo_inv.pt", "pose_deform"),
        ("part_level.pt", "pose_deform"),
        ("shape_quadruped_stylized.pt", "shape"),
        ("pose_deform_quadruped_stylized.pt", "pose_deform"),
        ("pose_transforms_quadruped.pt", "pose_deform"),
        ("pose_kinematic_quadruped.pt", "pose_deform"),
        ("part_level_quadruped_stylized.pt", "pose_deform"),
    ],
)
def test_committed_checkpoints_load_through_the_helper(name, kind):
    path = REPO_ROOT / "checkpoints" / name
    assert path.exists(), f"committed checkpoint {name} is missing"
    ck = load_checkpoint(path, kind)
    # The command as it was run (zptlib.train_* before the layered package, zptlib.train.train_* after).
    assert (
        ck["command"].startswith(("python -m zptlib.train_", "python -m zptlib.train.train_"))
        and ck["final_losses"]
    )
