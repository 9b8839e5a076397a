"""Saving and loading checkpoints: one layout and one atomic writer for every trainer.

A checkpoint is a ``torch.save`` dict (as nanoGPT stores ``model_args`` beside the weights)::

    kind                "shape" or "pose_prior" (what the file holds; checked on load)
    config              the config dataclass as a plain dict (nested dataclasses nested)
    state_dict          the weights
    data_manifest_hash  hash of the training data (one string, or one per dataset)
    command             the command that trained it (to re-train)
    final_losses        dict of the last logged losses
    history             the loss curve
    ...                 trainer-specific extras (names, wall time, steps done, ...)

The write goes to ``<path>.tmp`` first and is renamed over ``path``, so a periodic save that is
interrupted never leaves a torn file. Files written before ``kind`` existed load unchanged (their
kind is taken as the one asked for).
"""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path
from typing import Any

import torch

#: Keys every checkpoint holds.
REQUIRED_KEYS = ("config", "state_dict", "data_manifest_hash", "command", "final_losses")


def save_checkpoint(path: str | Path, **entries) -> dict:
    """Write :func:`make_checkpoint` ``(**entries)`` atomically to ``path``; returns the dict written."""
    return write_checkpoint(path, make_checkpoint(**entries))


def write_checkpoint(path: str | Path, ckpt: dict) -> dict:
    """Write a checkpoint dict atomically: to ``<path>.tmp`` first, then renamed over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(ckpt, tmp)
    tmp.replace(path)
    return ckpt


def make_checkpoint(
    *,
    kind: str,
    config: Any,
    state_dict: dict,
    data_manifest_hash: str | dict,
    command: str,
    final_losses: dict,
    history: Any = None,
    **extra,
) -> dict:
    """A checkpoint dict in the kit's layout (see the module docstring).

    Parameters
    ----------
    kind : what the file holds, e.g. ``"shape"``.
    config : a config dataclass (stored with :func:`dataclasses.asdict`) or a plain dict.
    state_dict : model weights.
    data_manifest_hash : hash(es) of the training data.
    command : the training command.
    final_losses : last logged losses.
    history : loss curve (any picklable value).
    extra : further entries.
    """
    cfg = dataclasses.asdict(config) if dataclasses.is_dataclass(config) else dict(config)
    return {
        "kind": kind,
        "config": cfg,
        "state_dict": state_dict,
        "data_manifest_hash": data_manifest_hash,
        "command": command,
        "final_losses": final_losses,
        "history": history,
        **extra,
    }


def load_checkpoint(
    path: str | Path, kind: str, *, device: str | torch.device = "cpu", hint: str = ""
) -> dict:
    """Read a checkpoint and check it holds a ``kind`` model.

    Parameters
    ----------
    path : the file.
    kind : expected kind (files without a ``kind`` entry are accepted as this kind).
    device : ``map_location`` of the tensors.
    hint : how to make the file, added to the error when it is missing.

    Raises
    ------
    FileNotFoundError : no file at ``path``.
    ValueError : not a checkpoint of this kind, or a required key is missing.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no {kind} checkpoint at {path}" + (f": {hint}" if hint else ""))
    try:
        ckpt = torch.load(path, map_location=device, weights_only=False)
    except Exception as exc:  # a truncated or foreign file
        raise ValueError(f"{path} is not a readable checkpoint: {exc}") from exc
    if not isinstance(ckpt, dict):
        raise ValueError(f"{path} is not a checkpoint dict")
    found = ckpt.get("kind", kind)
    if found != kind:
        raise ValueError(f"{path} holds a {found!r} checkpoint, not {kind!r}")
    missing = [k for k in REQUIRED_KEYS if k not in ckpt]
    if missing:
        raise ValueError(f"{path} is not a {kind} checkpoint (missing {missing})")
    return ckpt


def config_from_dict(cls, data: dict):
    """Rebuild a (frozen) config dataclass from :func:`dataclasses.asdict` output.

    Lists become tuples where the field is annotated as a tuple, nested dataclass fields are
    rebuilt recursively, and keys the class does not know raise ``ValueError`` (a checkpoint from
    another version of the code).
    """
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ValueError(f"{cls.__name__} has no fields {sorted(unknown)}")
    kw = {}
    for k, v in data.items():
        t = hints.get(k)
        if dataclasses.is_dataclass(t) and isinstance(v, dict):
            v = config_from_dict(t, v)
        elif isinstance(v, list) and (typing.get_origin(t) is tuple or t is tuple):
            v = tuple(v)
        kw[k] = v
    return cls(**kw)
