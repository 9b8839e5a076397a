"""Loading the modules a transfer runs (shape, pose prior, pose deformation and the source avatar:
:func:`load_human_models`, :func:`load_quadruped_models`; :func:`zptlib.pipeline.skeletons.load_models`
picks one by skeleton) and the driving avatar of test-time training (:func:`source_avatar`,
:func:`driving_code`).

Checkpoints are read once per process: the modules of a pose checkpoint are kept by its resolved
path, modification time and size (and its shape checkpoint's), so calls that name one file in
different ways share one :class:`Models`, and a file rewritten in place is read again."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


from zptlib import REPO_ROOT
from zptlib.pipeline.config import METHODS, SKELETON_METHODS
from zptlib.pipeline.sources import default_avatar


@dataclass
class Models:
    """The committed checkpoints :func:`transfer` runs on.

    Attributes
    ----------
    pose_model : :class:`~zptlib.models.pose_deform.PoseDeformation` (never modified: TTT adapts a copy).
    shape_model : the :class:`~zptlib.models.shape.ShapeAutoDecoder` its codes come from.
    prior : the :class:`~zptlib.models.pose_prior.PosePrior`.
    shape_checkpoint : path of the shape checkpoint (part of the cache key).
    skeleton : ``"human"`` or ``"quadruped"``, the rig the modules are for.
    avatar : the source avatar (None: the average human; the average quadruped for quadrupeds).
    """

    pose_model: object = field(repr=False)
    shape_model: object = field(repr=False)
    prior: object = field(repr=False)
    shape_checkpoint: str
    skeleton: str = "human"
    avatar: object = field(default=None, repr=False)


def load_human_models(pose_checkpoint: str | None = None, method: str = "ours") -> Models:
    """The human pose module, the shape module it was trained with and the pose prior.

    Parameters
    ----------
    pose_checkpoint : path of a pose-deformation checkpoint (default: the one of ``method``,
        :data:`METHODS`); its config names the shape checkpoint.
    method : a key of :data:`METHODS` (``"skinning"`` loads the committed modules: it still needs
        the pose prior and, for the parts, the shape module).
    """
    from zptlib.models.pose_deform import COMMITTED_CHECKPOINT, load_pose_deform
    from zptlib.models.pose_prior import load_pose_prior
    from zptlib.models.shape import load_shape_model

    if method not in METHODS:
        raise ValueError(f"method must be one of {tuple(METHODS)}, got {method!r}")
    file = METHODS[method] or COMMITTED_CHECKPOINT
    path = Path(pose_checkpoint) if pose_checkpoint else REPO_ROOT / "checkpoints" / file
    if not path.exists():
        raise ValueError(f"the {method!r} pose checkpoint is missing: {path}")

    def load() -> Models:
        pose_model, ck = load_pose_deform(path)
        shape_path = (REPO_ROOT / ck["config"]["shape_checkpoint"]).resolve()
        shape_model = load_shape_model(shape_path)[0]
        return Models(pose_model, shape_model, load_pose_prior(), str(shape_path))

    return _once_per_file(path, "human", load)


def load_quadruped_models(pose_checkpoint: str | None = None, method: str = "ours") -> Models:
    """The quadruped modules (:func:`zptlib.core.quadruped.pose_checkpoint`; a missing one is an error
    naming the training commands), their prior and the average quadruped as the source avatar.

    Parameters are :func:`load_human_models`'s; ``method`` one of :data:`QUADRUPED_METHODS`.
    """
    return load_animal_models(pose_checkpoint, method, "quadruped")


def load_creature_models(pose_checkpoint: str | None = None, method: str = "ours") -> Models:
    """:func:`load_quadruped_models` for two-legged creatures (:mod:`zptlib.core.creature`)."""
    return load_animal_models(pose_checkpoint, method, "creature")


def load_animal_models(pose_checkpoint: str | None, method: str, skeleton: str) -> Models:
    """The modules of an animal skeleton (:data:`zptlib.core.animal.ANIMALS`): its pose checkpoint (a
    missing one is an error naming the training commands), the shape module it names, its prior and
    its average animal as the source avatar."""
    from zptlib.core.animal import animal
    from zptlib.models.pose_deform import load_pose_deform
    from zptlib.models.shape import load_shape_model

    kind = animal(skeleton)
    methods = SKELETON_METHODS[skeleton]
    if method not in METHODS:
        raise ValueError(f"method must be one of {tuple(METHODS)}, got {method!r}")
    if method not in methods:
        raise ValueError(f"method {method!r} has no {kind.noun} module; use one of {methods}")
    if method == "part-level" and pose_checkpoint is None:
        pose_checkpoint = REPO_ROOT / "checkpoints" / kind.part_level_checkpoint
    path = Path(kind.pose_checkpoint(pose_checkpoint))

    def load() -> Models:
        pose_model, ck = load_pose_deform(path)
        shape_path = (REPO_ROOT / ck["config"]["shape_checkpoint"]).resolve()
        shape_model = load_shape_model(shape_path)[0]
        return Models(
            pose_model, shape_model, pose_model.pose_prior, str(shape_path), skeleton, kind.average()
        )

    return _once_per_file(path, skeleton, load)


def _file_identity(path: str | Path) -> tuple[str, int, int] | None:
    """``(resolved path, mtime in ns, size)`` of a file, None when it cannot be read."""
    try:
        p = Path(path).resolve()
        st = p.stat()
    except OSError:
        return None
    return str(p), st.st_mtime_ns, st.st_size


def _once_per_file(path: Path, skeleton: str, load) -> Models:
    """``load()``'s :class:`Models` of the pose checkpoint ``path``, read once per process per version
    of the file and of its shape checkpoint (one entry per resolved path: a rewrite replaces it)."""
    ident = _file_identity(path)
    if ident is None:  # cannot stat it: let the loader raise its own error
        return load()
    slot = (skeleton, ident[0])
    hit = _LOADED.get(slot)
    if hit is not None and hit[0] == ident and _file_identity(hit[2].shape_checkpoint) == hit[1]:
        return hit[2]
    models = load()
    _LOADED[slot] = (ident, _file_identity(models.shape_checkpoint), models)
    return models


def source_avatar(models: Models):
    """The models' source avatar: the average human unless the models name another."""
    return models.avatar if models.avatar is not None else default_avatar()


def driving_code(models: Models, seed: int):
    """The source avatar's shape fit with the shape module the pose module reads (once per process)."""
    key = (models.shape_checkpoint, seed)
    hit = _DRIVING_CODES.get(key)
    if hit is None:
        from zptlib.fitting.shape_fit import fit_shape_code

        a = source_avatar(models)
        hit = _DRIVING_CODES[key] = fit_shape_code(models.shape_model, a, seed=seed)
    return hit


_DRIVING_CODES: dict = {}
# (skeleton, resolved pose checkpoint) -> (its identity, its shape checkpoint's, Models): _once_per_file.
_LOADED: dict = {}
