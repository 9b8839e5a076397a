"""Build the kinematic pose module: a trained ``M``'s blend weights, the pose's own rotations, and a
joint regressor fitted on the training characters' rigs.

Usage::

    python -m zptlib.train.train_joints --preset full [--from checkpoints/pose_transforms.pt] [--ridge 1e-3]
        [--codes fit|train] [--weight-steps 1500] [--regressor-sets clothed-train] [--pose-steps 0] [--residual]
        [--out checkpoints/pose_kinematic.pt]

``M``'s ``"parts"`` head with one transform per joint blends 21 rigid transforms that its transform
net ``T(s, m)`` predicts; the error of a trained ``M`` sits in ``T``, not in the weights
(docs/design_notes.md, "Kinematic pose module"). The kinematic module
(:class:`zptlib.models.pose_deform.PoseDeformConfig` ``kinematic``) keeps the trained module's blend-weight
net ``w(x, s)`` (and, with ``--residual``, its residual), drops ``T`` and moves the joints' regions by
forward kinematics of the decoded pose about rest joints read from ``w`` over the character's surface
(:mod:`zptlib.models.joints`)::

    x' = sum_j w_j(x, s) (R_j(m) (x - J_j) + p_j),    J = [f(w, x), 1] A

with ``R_j(m)`` the decoded pose's global bone rotations, ``p_j`` the posed joints
(:func:`zptlib.models.part_transforms.kinematic_transforms`), ``f`` the area-weighted centroid features of
:func:`zptlib.models.joints.centroid_features` and ``A`` the ridge least-squares regressor (``--ridge``)
fitted, on the characters the pose module was trained on (its config's ``pose_characters`` sets and
shape codes) and on ``--regressor-sets``, from those features to their rigs' joints. The weights are read with each character's code as
:func:`zptlib.fitting.shape_fit.fit_shape_code` finds it (``--codes fit``, the default), the code ``M`` is
given for an unseen character, rather than its training code (``--codes train``). The fits are
cached under ``data/<preset>/shape_fits/``. Deterministic.

``--weight-steps N`` first fine-tunes the blend-weight net alone, ``N`` Adam steps of the
cross-entropy to the training rigs' own weights with the fitted codes (:func:`finetune_weights`):
under the kinematic head the rig's weights are the right ones, while the trained ``w`` was learnt for
the transform net.

``--regressor-sets`` (default :data:`REGRESSOR_SETS`: the 48 clothed humans of ``clothed-train``,
drawn by the clothed-test generator with a seed of their own; nothing else in the kit trains on them)
adds rigs whose garments move a region's centroid off the body, which the training rigs (naked humans
and stylized characters) do not show the regressor.

``--pose-steps N`` then fine-tunes the weights through the whole kinematic deformation, the joints
estimated from them included (:func:`finetune_deformation`), and fits the regressor again; measured
and not used by the committed module.

Each choice was made on validation characters: docs/design_notes.md, "Kinematic pose module".
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from zptlib import REPO_ROOT
from zptlib.io import checkpoint as ckpt_io
from zptlib.core import mesh as meshlib
from zptlib.models.joints import centroid_features, fit_joint_regressor, point_masses, predict_joints
from zptlib.models.deform_mesh import weights_chunked
from zptlib.models.pose_deform import CHECKPOINT_KIND, PoseDeformation, load_pose_deform
from zptlib.core.presets import PRESETS
from zptlib.models.shape import normalize_points

#: Tikhonov weight of the regressor, chosen on validation characters (``docs/design_notes.md``).
RIDGE = 1e-3
#: Share of the training characters held out to report the regressor's error before the final fit.
HELD_OUT = 0.1
#: Sets the joint regressor is fitted on besides the pose module's training characters: clothed
#: humans (the ``clothed-train`` set, ``make data SET=clothed-train``, a seed of its own), whose
#: garments move the region centroids off the body's (module docstring).
REGRESSOR_SETS = ("clothed-train",)
#: Where the codes the weights are read with come from (module docstring).
CODE_SOURCES = ("fit", "train")


def fitted_codes(shape_model, characters, *, seed: int = 0, cache_dir: str | Path | None = None,
                 progress: bool = False):  # fmt: skip
    """Every character's code (and local grid) as :func:`zptlib.fitting.shape_fit.fit_shape_code` finds it
    with ``seed``: a :class:`zptlib.train.pose_data.CodeTable` whose sources are all ``"fit"``.

    The fits are cached in ``cache_dir`` (default: none), one file per shape module (the hash of
    what the fit reads, :func:`zptlib.fitting.shape_fit.fit_key`), fit recipe and seed; an entry is re-used only for a character of the same name
    and rest height. The file is re-written every 25 fits, so an interrupted run keeps its fits.
    """
    import hashlib

    from tqdm.auto import tqdm

    from zptlib.fitting.shape_fit import fit_key, fit_recipe, fit_shape_code
    from zptlib.train.pose_data import CodeTable

    cache: dict = {}
    path = None
    if cache_dir is not None:
        digest = fit_key(shape_model)
        recipe = fit_recipe(getattr(shape_model, "skeleton", "human"))
        path = (
            Path(cache_dir)
            / f"{digest}-{hashlib.sha256(f'{recipe};seed={seed}'.encode()).hexdigest()[:8]}.pt"
        )
        if path.exists():
            cache = torch.load(path, weights_only=False)
    codes, local, fresh = [], [], 0
    for c in tqdm(characters, desc="fitting shape codes", disable=not progress, mininterval=5.0):
        hit = cache.get(c.name)
        if hit is None or abs(hit["height"] - float(c.height)) > 1e-4:
            fit = fit_shape_code(shape_model, c, seed=seed)
            hit = cache[c.name] = {"height": float(c.height), "code": fit.code.detach().clone(),
                                   "local": None if fit.local is None else fit.local.detach().clone()}  # fmt: skip
            fresh += 1
            if path is not None and fresh % 25 == 0:
                ckpt_io.write_checkpoint(path, cache)
        codes.append(hit["code"])
        local.append(hit["local"])
    if path is not None and fresh:
        ckpt_io.write_checkpoint(path, cache)
    stacked = None if any(z is None for z in local) else torch.stack(local)
    return CodeTable(torch.stack(codes), stacked, ["fit"] * len(characters))


def _batch_config(model: PoseDeformation, train_config=None):
    """The :class:`~zptlib.train.pose_config.PoseTrainConfig` the fine-tunes draw batches with: the
    defaults (batch, points, code noise: what a batch reads) with the base run's sets and pools
    (``train_config``, which make it valid for the base's skeleton), else the human recipe's."""
    from zptlib.train.pose_config import PoseTrainConfig

    if train_config is None:
        return PoseTrainConfig(model=model.config, pose_characters="all")
    t = train_config
    return PoseTrainConfig(model=model.config, pose_characters=t.pose_characters, n_motion_clips=t.n_motion_clips,
                           motion_poses=t.motion_poses, pose_prior_checkpoint=t.pose_prior_checkpoint)  # fmt: skip


def cosine_lr(lr: float, step: int, steps: int, floor: float = 0.01) -> float:
    """The fine-tunes' rate at ``step`` of ``steps``: ``lr`` cosine-decayed to ``floor * lr``."""
    return lr * (floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * step / max(steps - 1, 1))))


def kinematic_module(base: PoseDeformation, residual: bool = False) -> PoseDeformation:
    """A kinematic module with ``base``'s blend weights (and residual), its regressor still zero."""
    c = base.config
    if c.head != "parts" or c.num_parts != c.skel.num_joints or c.part_source != "learned":
        raise ValueError(
            "the kinematic module takes a 'parts' head with learned weights and one transform per joint "
            f"(num_parts={c.skel.num_joints}); got head={c.head!r}, num_parts={c.num_parts}, "
            f"part_source={c.part_source!r}"
        )
    if residual and base.residual is None:
        raise ValueError("the base module has no residual to keep")
    model = PoseDeformation(replace(c, kinematic=True, residual=residual), base.pose_prior)
    own = model.state_dict()
    model.load_state_dict({**own, **{k: v for k, v in base.state_dict().items() if k in own}})
    return model.eval()


@torch.no_grad()
def character_features(model: PoseDeformation, character, code: torch.Tensor, shape_model=None,
                       local=None, chunk: int = 8192) -> torch.Tensor:  # fmt: skip
    """:func:`zptlib.models.joints.centroid_features` of ``model``'s weights over a character's mesh."""
    v, f = meshlib.as_mesh(character)
    h = meshlib.height(v)
    x = torch.as_tensor(normalize_points(np.asarray(v, dtype=np.float32), h))
    s = torch.as_tensor(code, dtype=torch.float32).reshape(1, -1)
    z = None if local is None else torch.as_tensor(local, dtype=torch.float32)[None]
    w = weights_chunked(model, x, s, shape_model, z, chunk)
    return centroid_features(x, w, torch.as_tensor(point_masses(v, f)), model.config.skel.parents)


def finetune_weights(model: PoseDeformation, inputs, steps: int, *, lr: float = 3e-4, seed: int = 0,
                     progress: bool = False, train_config=None) -> list[float]:  # fmt: skip
    """Fine-tune the blend-weight net alone towards the training characters' own skinning weights.

    ``L_W = -mean_x sum_j w*_j(x) log w_j(x)`` (cross-entropy, the term of
    :func:`zptlib.train.pose_batches.batch_losses`) on the surface samples of
    :func:`zptlib.train.pose_batches.draw_batch` (its batch, its code noise and dropout), with
    ``inputs.data.codes`` as the codes. Under the kinematic head the rig's own weights are exactly
    right (with the rig's joints they reproduce the ground truth), while ``M``'s weights
    were trained for its learned transforms and with training codes. Adam, ``lr`` cosine-decayed to
    1 %; returns the loss of every step. ``train_config``: the base module's
    :class:`~zptlib.train.pose_config.PoseTrainConfig` (its batch and pools; default: the human recipe's).
    """
    from tqdm.auto import tqdm

    from zptlib.train.pose_batches import draw_batch

    cfg = _batch_config(model, train_config)
    params = list(model.assign.parameters())
    opt = torch.optim.Adam(params, lr=lr)
    gen = torch.Generator().manual_seed(seed)
    losses = []
    model.train()
    for step in tqdm(range(steps), desc="blend weights", disable=not progress, mininterval=5.0):
        for grp in opt.param_groups:
            grp["lr"] = cosine_lr(lr, step, steps)
        b = draw_batch(inputs.data, inputs.pose_prior, cfg, gen)
        w = model.part_weights(b.x, b.code)
        loss = -(b.skin_weights * w.clamp_min(1e-8).log()).sum(-1).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    model.eval()
    return losses


def finetune_deformation(model: PoseDeformation, inputs, steps: int, *, lr: float = 1e-4, batch: int = 32,
                         joint_points: int = 512, weight_ce: float = 1e-3, seed: int = 0,
                         progress: bool = False, train_config=None) -> list[float]:  # fmt: skip
    """Fine-tune the blend-weight net through the whole kinematic deformation, joints included.

    ``L = L_D + weight_ce * L_W``: the deformation loss (paper Sec. 4.2, :func:`zptlib.models.pose_deform.
    deformation_loss`) of :func:`zptlib.train.pose_batches.draw_batch`'s pairs (``batch`` of them, its code
    noise and dropout, ``inputs.data.codes`` as the codes), where each pair's rest joints are the
    module's own estimate, :func:`zptlib.models.joints.predict_joints` with the fixed regressor of the
    centroid features of the weights at ``joint_points`` area-uniform samples of the character's
    surface; plus the cross-entropy to the rig's weights (:func:`finetune_weights`) that keeps the
    regions the regressor reads (``L_D`` of a 1 cm error is about 1e-4 in the unit-height frame and
    the cross-entropy about 0.3, hence the small default ``weight_ce``). The gradient reaches the weights both through the blend and through
    the joints, so the weights learn where the joints they imply sit. Adam, ``lr`` cosine-decayed to
    1 %; returns every step's ``L_D`` as a point error (cm at 1 m, mean over points).
    """
    from tqdm.auto import tqdm

    from zptlib.models.pose_deform import deformation_loss
    from zptlib.train.pose_batches import draw_batch, posed_samples

    cfg = replace(_batch_config(model, train_config), batch_size=batch)
    parents = model.config.skel.parents
    A = model.joint_regressor.detach()
    params = list(model.assign.parameters())
    opt = torch.optim.Adam(params, lr=lr)
    gen = torch.Generator().manual_seed(seed)
    data = inputs.data
    masses = torch.full((joint_points,), 1.0 / joint_points, dtype=torch.float64)
    eye = torch.eye(3).expand(batch, model.config.skel.num_joints, 3, 3)
    errs = []
    model.train()
    for step in tqdm(range(steps), desc="deformation", disable=not progress, mininterval=5.0):
        for grp in opt.param_groups:
            grp["lr"] = cosine_lr(lr, step, steps)
        b = draw_batch(data, inputs.pose_prior, cfg, gen)
        idx = torch.randint(data.corners.shape[1], (batch, joint_points), generator=gen)
        rest, _ = posed_samples(data, b.rows, idx, eye)
        xj = rest / data.heights[b.rows][:, None, None] - rest.new_tensor([0.0, 0.5, 0.0])
        wj = model.part_weights(xj, b.code)
        feats = torch.stack([centroid_features(xj[i], wj[i], masses, parents) for i in range(batch)])
        joints = (feats @ A[:-1] + A[-1]).reshape(batch, -1, 3).float()
        out = model.decompose(b.x, b.code, b.pose_code, joints=joints)
        loss = deformation_loss(out.offset, b.dx)
        if weight_ce > 0:
            loss = loss + weight_ce * -(b.skin_weights * out.weights.clamp_min(1e-8).log()).sum(-1).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        errs.append(float((out.offset.detach() - b.dx).norm(dim=-1).mean() * 100.0))
    model.eval()
    return errs


def main(argv: list[str] | None = None) -> int:
    from tqdm.auto import tqdm

    from zptlib.io import datasets
    from zptlib.models.shape import load_shape_model
    from zptlib.train.pose_config import POSE_SETS
    from zptlib.train.pose_data import shape_codes

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--preset", choices=PRESETS, default="full")
    p.add_argument("--from", dest="base", default=str(REPO_ROOT / "checkpoints" / "pose_transforms.pt"))
    p.add_argument("--ridge", type=float, default=RIDGE)
    p.add_argument("--codes", choices=CODE_SOURCES, default="fit",
                   help="read the weights with fitted codes (as at test time) or the training codes")  # fmt: skip
    p.add_argument("--residual", action="store_true", help="keep the base module's residual MLP")
    p.add_argument("--regressor-sets", nargs="*", default=list(REGRESSOR_SETS),
                   help="sets whose rigs the joint regressor is also fitted on (nothing else reads them)")  # fmt: skip
    p.add_argument("--weight-steps", type=int, default=0,
                   help="fine-tune the blend weights towards the rigs' own for this many steps first (0: off)")  # fmt: skip
    p.add_argument("--weight-lr", type=float, default=3e-4)
    p.add_argument("--pose-steps", type=int, default=0,
                   help="then fine-tune the weights through the deformation, joints included, for this many steps (0: off)")  # fmt: skip
    p.add_argument("--pose-lr", type=float, default=1e-4)
    p.add_argument("--pose-weight-ce", type=float, default=1e-3,
                   help="weight of the cross-entropy to the rigs' weights in the deformation fine-tune")  # fmt: skip
    p.add_argument("--out", default=str(REPO_ROOT / "checkpoints" / "pose_kinematic.pt"))
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    t0 = time.time()
    base, base_ck = load_pose_deform(a.base)
    model = kinematic_module(base, residual=a.residual)
    cfg = dict(base_ck["config"])
    shape_model, shape_ckpt = load_shape_model(REPO_ROOT / cfg["shape_checkpoint"])
    skel = model.config.skel
    chars, hashes = [], {}
    for name in POSE_SETS[cfg["pose_characters"]]:
        cs, _, manifest = datasets.load_character_set(name, a.preset, samples=False)
        hashes[name] = datasets.manifest_hash(manifest)
        chars += [c for c in cs if c.skeleton.name == skel.name]
    if a.codes == "fit":
        table = fitted_codes(shape_model, chars, seed=cfg["seed"],
                             cache_dir=REPO_ROOT / "data" / a.preset / "shape_fits", progress=not a.no_progress)  # fmt: skip
    else:  # the codes the base module was trained with
        table = shape_codes(
            shape_model, shape_ckpt, chars, cfg.get("missing_codes", "error"), seed=cfg["seed"]
        )
    # Characters only the regressor reads (clothed humans), always with their fitted codes.
    extra = []
    for name in a.regressor_sets:
        cs, _, manifest = datasets.load_character_set(name, a.preset, samples=False)
        hashes[name] = datasets.manifest_hash(manifest)
        extra += [c for c in cs if c.skeleton.name == skel.name]
    extra_table = fitted_codes(shape_model, extra, seed=cfg["seed"], cache_dir=REPO_ROOT / "data" / a.preset
                               / "shape_fits", progress=not a.no_progress) if extra else None  # fmt: skip
    weight_losses, pose_errs, inputs = [], [], None

    def training_inputs():
        from zptlib.train.pose_config import PoseTrainConfig
        from zptlib.train.pose_data import load_training_data

        # Only the data fields matter here; a kinematic base has no residual to penalise.
        tcfg = ckpt_io.config_from_dict(PoseTrainConfig, {**cfg, "residual_penalty": 0.0})
        tcfg = replace(tcfg, preset=a.preset)
        data = load_training_data(tcfg, progress=not a.no_progress)
        row = {c.name: i for i, c in enumerate(chars)}
        data.data.codes = torch.stack([table.codes[row[n]] for n in data.data.names]).float()
        return data

    if a.weight_steps > 0:
        inputs = training_inputs()
        weight_losses = finetune_weights(model, inputs, a.weight_steps, lr=a.weight_lr, seed=cfg["seed"],
                                         progress=not a.no_progress, train_config=inputs.config)  # fmt: skip
    rows = [(c, table, i) for i, c in enumerate(chars)] + [(c, extra_table, i) for i, c in enumerate(extra)]
    J = np.stack(
        [
            normalize_points(np.asarray(c.joints, dtype=np.float64), meshlib.height(c.vertices))
            for c, _, _ in rows
        ]
    )
    # A held-out error (a seeded tenth of the characters) before every fit on all of them.
    order = np.random.default_rng(0).permutation(len(rows))
    n_out = max(1, round(HELD_OUT * len(rows)))
    out_rows, in_rows = order[:n_out], order[n_out:]

    def fit_regressor() -> tuple[np.ndarray, float, float]:
        feats = []
        for c, t, i in tqdm(rows, desc="joint features", disable=a.no_progress, mininterval=5.0):
            local = None if t.local is None or not model.config.needs_shape_module else t.local[i]
            feats.append(character_features(model, c, t.codes[i], shape_model, local).numpy())
        F = np.stack(feats)

        def err_cm(A, rows) -> float:
            pred = torch.stack(
                [predict_joints(torch.as_tensor(A), torch.as_tensor(F[r])) for r in rows]
            ).numpy()
            return float(np.linalg.norm(pred - J[rows], axis=-1)[:, 1:].mean() * 100)

        held = err_cm(fit_joint_regressor(F[in_rows], J[in_rows], a.ridge), out_rows)
        A = fit_joint_regressor(F, J, a.ridge)
        with torch.no_grad():
            model.joint_regressor.copy_(torch.as_tensor(A))
        return F, err_cm(A, np.arange(len(F))), held

    F, err, held = fit_regressor()
    final = {"joint_err_cm": err, "held_out_joint_err_cm": held}
    if a.pose_steps > 0:
        inputs = inputs or training_inputs()
        pose_errs = finetune_deformation(model, inputs, a.pose_steps, lr=a.pose_lr, weight_ce=a.pose_weight_ce,
                                         seed=cfg["seed"], progress=not a.no_progress,
                                         train_config=inputs.config)  # fmt: skip
        # The weights moved: the regressor is fitted again to what they now say.
        F, err, held = fit_regressor()
        final.update(joint_err_cm=err, held_out_joint_err_cm=held, pose_err_cm_first=float(np.mean(pose_errs[:50])),
                     pose_err_cm=float(np.mean(pose_errs[-50:])))  # fmt: skip
    if weight_losses:
        final["weight_ce_first"] = float(np.mean(weight_losses[:50]))
        final["weight_ce"] = float(np.mean(weight_losses[-50:]))
    train_cfg = {**cfg, "model": {**cfg["model"], "kinematic": True, "residual": a.residual}}
    command = "python -m zptlib.train.train_joints " + " ".join(sys.argv[1:] if argv is None else argv)
    ck = ckpt_io.make_checkpoint(
        kind=CHECKPOINT_KIND, config=train_cfg, state_dict=model.state_dict(),
        data_manifest_hash=hashes, command=command.strip(), final_losses=final,
        # The curve of the run that trained the weights this module keeps (nothing else is trained).
        history=base_ck.get("history"), base_final_losses=base_ck.get("final_losses"),
        steps_done=base_ck.get("steps_done"),
        pose_prior_config=base_ck.get("pose_prior_config"), mean_code=base_ck.get("mean_code"),
        joint_regressor={"from": str(Path(a.base).resolve().relative_to(REPO_ROOT)) if Path(a.base).resolve()
                         .is_relative_to(REPO_ROOT) else str(a.base), "ridge": a.ridge, "codes": a.codes, "characters": len(F), "regressor_sets": list(a.regressor_sets), "weight_steps": a.weight_steps,
                         "weight_lr": a.weight_lr, "weight_losses": weight_losses, "pose_steps": a.pose_steps,
                         "pose_lr": a.pose_lr, "pose_weight_ce": a.pose_weight_ce, "pose_errs": pose_errs,
                         "features": int(F.shape[1])},
        base_command=base_ck.get("command"), train_seconds=round(time.time() - t0, 2),
        torch_version=torch.__version__,
    )  # fmt: skip
    ckpt_io.write_checkpoint(a.out, ck)
    print(f"[joints] {len(F)} characters, joint error {final['joint_err_cm']:.2f} cm at 1 m "
          f"(held-out tenth {held:.2f} cm); wrote {a.out} in {ck['train_seconds']:.0f} s")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
