"""Real rigged characters as a benchmark: the sets ``real-val`` and ``real-test``, and a third pool
``real-train`` for building and choosing.

Each asset of ``data_gen/real_assets/sources.json`` (openly licensed rigged characters from public
repositories; licence, author, repository, commit, path and sha256 recorded there and in
``ATTRIBUTION.md``) becomes one benchmark character:

- **rest**: the rig's bind pose read by :func:`zptlib.io.gltf_rig.read_rig`, in the file's own frame
  (glTF: metres, +Y up, facing +Z; a VRM 0.x avatar faces -Z; a file that breaks the convention
  records its own ``up`` / ``forward`` in ``sources.json``), and its triangles;
- **parts**: per-vertex labels from the rig's bone names (:mod:`zptlib.io.rig_parts`), in the human
  table for bipeds and creatures and in the quadruped table for quadrupeds;
- **poses**: ``N`` frames posed by the character's **own skinning**: of its own clips; else of the
  clips of the file named by ``clip_source`` (the same skeleton: each joint turned by the other
  file's world rotation relative to its rest, :meth:`~zptlib.io.gltf_rig.RiggedMesh.joint_world_from_rotations`);
  else, for a humanoid with no clips at all, of the kit's motions (validation clips for
  ``real-val``, the 28 test motions for ``real-test``, training clips,
  :func:`data_gen.train_motions.train_motions`, for ``real-train``) read onto its bones. Frames are chosen far
  from the rest and from each other (farthest-point sampling on the joints), never where a bone's
  scale collapses (a hidden prop) and never at rest; the root's translation is removed (the
  benchmarks' convention: the pose, not the travel);
- **source joints**: the posed positions of the bones that map onto our 21 joints, in the
  canonical axes: the pose source every method is driven by (:class:`zptlib.pipeline.transfer.Joints`).

Splits: a record with an explicit ``split`` (``"train"``) is in that split and nowhere else; within
each class (realistic, stylized, creature, quadruped) the other characters are ordered by the sha256
of their id and dealt alternately to test and validation (so adding ``split`` records never moves a
validation or test character). ``real-train`` characters are for building and choosing (frame
detection, part labels, later training); every choice that the tables depend on is made on
``real-val``; ``real-test`` is read only by the tables. Assets whose licence does not allow
committing them (``committed: false``) are read from ``$ZPT_REAL_ASSETS`` or from a local mirror of
their repository when present and skipped with a message otherwise.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
from pathlib import Path

import numpy as np

from zptlib import REPO_ROOT
from zptlib.core.frame import axes_to_canonical
from zptlib.io.gltf_rig import RiggedMesh, read_rig
from zptlib.core.presets import REAL_FRAMES, preset_name
from zptlib.io.rig_motion import joint_turns, joints_carrying_their_own
from zptlib.io.rig_parts import coincident_bones, map_rig
from zptlib.core.skeleton import HUMAN, QUADRUPED
from zptlib.core.skeleton import get as get_skeleton

ASSET_DIR = REPO_ROOT / "data_gen" / "real_assets"
SOURCES = ASSET_DIR / "sources.json"
CLASSES = ("realistic", "stylized", "creature", "quadruped")
SPLITS = ("val", "test")
#: Splits a record may name explicitly (its ``split`` field); such a record is never dealt to
#: ``SPLITS``.
EXPLICIT_SPLITS = ("train",)
#: Clips of the kit's training motions read onto a clip-less humanoid of ``real-train``.
TRAIN_MOTION_CLIPS = 12
#: Environment variable naming a folder with assets that are not committed (``<id>.<ext>`` or the
#: file name of ``path``).
ASSETS_ENV = "ZPT_REAL_ASSETS"
MIRROR = Path("/work/.mirror")
FPS = 30.0
#: Frames of a clip considered at most (evenly spread over it).
MAX_CLIP_FRAMES = 90
#: A frame where some joint's scale falls below this fraction of its rest (or above its inverse)
#: hides or squashes a prop: not a pose to transfer.
SCALE_COLLAPSE = 0.5
#: A frame whose joints all stay within this fraction of the height of the rest is "at rest".
NEAR_REST = 0.02


def load_sources(path: Path = SOURCES) -> list[dict]:
    """The asset records (see the module docstring); [] when there is no list."""
    if not path.exists():
        return []
    return json.loads(path.read_text())


def usable(entry: dict) -> bool:
    """A character of the suite: not a clip library, a licence that is known to be open (an asset
    whose licence could not be established, ``LicenseRef-...``, is listed but never used), and no
    ``excluded`` reason (e.g. a fifth copy of one skeleton family)."""
    if entry.get("excluded"):  # a reason recorded in sources.json
        return False
    return entry.get("kind", "character") == "character" and not str(entry.get("licence", "")).startswith(
        "LicenseRef"
    )


def split_of(sources: list[dict]) -> dict[str, str]:
    """``id -> "val" | "test" | "train"`` for every usable character (:func:`usable`).

    A record with an explicit ``split`` (one of :data:`EXPLICIT_SPLITS`) is in that split; the
    others of each class are dealt alternately to test and validation by the sha256 of their id,
    exactly as if the explicit ones were not listed.
    """
    out: dict[str, str] = {}
    for s in sources:
        if s.get("split") is not None and usable(s):
            if s["split"] not in EXPLICIT_SPLITS:
                raise ValueError(f"{s['id']}: split {s['split']!r} is not one of {EXPLICIT_SPLITS}")
            out[s["id"]] = s["split"]
    for cls in CLASSES:
        ids = sorted(
            (s["id"] for s in sources if s.get("class") == cls and usable(s) and s.get("split") is None),
            key=lambda i: hashlib.sha256(i.encode()).hexdigest(),
        )
        for k, i in enumerate(ids):
            out[i] = SPLITS[(k + 1) % 2]  # the first of each class to test, then alternately
    return out


def asset_file(entry: dict) -> Path | None:
    """Where an asset's bytes are on this machine (committed, ``$ZPT_REAL_ASSETS``, a mirror), or None.

    A file found is checked against the recorded sha256; a mismatch raises ``ValueError``.
    """
    name = Path(entry.get("file") or f"{entry['id']}{Path(entry.get('path', '')).suffix}")
    cands = [ASSET_DIR / name] if entry.get("file") else []
    env = os.environ.get(ASSETS_ENV)
    if env:
        d = Path(env)
        cands += [d / name.name, d / Path(entry.get("path", "")).name]
    for c in cands:
        if c.is_file():
            return _checked(c, entry)
    repo = entry.get("repo")
    if repo and entry.get("commit") and entry.get("path"):
        git = MIRROR / repo.replace("/", "+") / "repo"
        if git.is_dir():
            cache = REPO_ROOT / "data" / "real-assets-cache" / name.name
            if not cache.exists():
                res = subprocess.run(
                    ["git", "-C", str(git), "show", f"{entry['commit']}:{entry['path']}"],
                    capture_output=True,
                    check=False,
                )
                if res.returncode != 0 or not res.stdout:
                    return None
                cache.parent.mkdir(parents=True, exist_ok=True)
                cache.write_bytes(res.stdout)
            return _checked(cache, entry)
    return None


def _checked(path: Path, entry: dict) -> Path:
    sha = entry.get("sha256")
    if sha and hashlib.sha256(path.read_bytes()).hexdigest() != sha:
        raise ValueError(f"{path}: sha256 differs from the one recorded for {entry['id']} in {SOURCES.name}")
    return path


# --------------------------------------------------------------------------------------------------
# Poses
# --------------------------------------------------------------------------------------------------


def frame_rotation(up: str, forward: str) -> np.ndarray:
    """(3, 3) rotation from a file's axes to the canonical ones (:func:`zptlib.core.frame.axes_to_canonical`).

    A file that breaks the glTF convention (a character facing +X) records its own frame in
    ``sources.json`` (``up``, ``forward``).
    """
    return axes_to_canonical(up, forward)


def _deltas_from_rig(src: RiggedMesh, clip, times: np.ndarray, rig: RiggedMesh) -> np.ndarray:
    """(T, J, 3, 3) world rotations of ``rig``'s joints from ``src``'s clip, by joint name."""
    g = src.joint_world(clip, times)
    rot = joint_turns(g, src.rest_joints)
    index = {n: k for k, n in enumerate(src.joint_names)}
    return _inherit(rig, [index.get(n) for n in rig.joint_names], rot)


def _inherit(rig: RiggedMesh, source_of: list, rot: np.ndarray) -> np.ndarray:
    n_t = len(rot)
    out = np.zeros((n_t, rig.num_joints, 3, 3))
    for j in range(rig.num_joints):
        s = source_of[j]
        if s is not None:
            out[:, j] = rot[:, s]
        elif rig.parents[j] >= 0:
            out[:, j] = out[:, rig.parents[j]]
        else:
            out[:, j] = np.eye(3)
    return out


def _deltas_from_motion(
    poses: np.ndarray, rig: RiggedMesh, joint_of: tuple, to_canon: np.ndarray
) -> np.ndarray:
    """(T, J, 3, 3) world rotations of ``rig``'s joints from the kit's (T, 21, 3) axis-angle poses."""
    from scipy.spatial.transform import Rotation

    n_t = len(poses)
    local = Rotation.from_rotvec(poses.reshape(-1, 3)).as_matrix().reshape(n_t, HUMAN.num_joints, 3, 3)
    world = np.zeros_like(local)
    for j, p in enumerate(HUMAN.parents):
        world[:, j] = local[:, j] if p < 0 else world[:, p] @ local[:, j]
    world = to_canon.T @ world @ to_canon  # the kit's rotations are in the canonical axes
    ours = {n: k for k, n in enumerate(HUMAN.joint_names)}
    return _inherit(rig, [ours.get(j) if j else None for j in joint_of], world)


def _candidates(rig: RiggedMesh, entry: dict, split: str, sources: dict[str, dict], joint_of: tuple,
                to_canon: np.ndarray, seed: int = 0):  # fmt: skip
    """Every candidate frame: (T, J, 4, 4) joint transforms, and the clip name of each frame."""
    worlds, labels = [], []
    own = [c for c in rig.clips if "rest" not in c.name.lower().replace("_", " ")]
    if own:
        for c in own:
            t = _spread(c.frame_times(FPS))
            worlds.append(rig.joint_world(c, t))
            labels += [c.name] * len(t)
        return np.concatenate(worlds), labels, "own clips"
    src_id = entry.get("clip_source")
    if src_id:
        src_entry = sources.get(src_id)
        path = asset_file(src_entry) if src_entry else None
        if path is not None:
            src = read_rig(path)
            for c in src.clips:
                if "rest" in c.name.lower().replace("_", " "):
                    continue
                t = _spread(c.frame_times(FPS))
                worlds.append(rig.joint_world_from_rotations(_deltas_from_rig(src, c, t, rig)))
                labels += [c.name] * len(t)
            if worlds:
                return np.concatenate(worlds), labels, f"clips of {src_id}"
    if entry["class"] in ("realistic", "stylized"):
        if split == "val":
            from data_gen.val_motions import val_motions

            motions = val_motions()
        elif split == "train":
            from data_gen.train_motions import train_motions

            motions = train_motions(TRAIN_MOTION_CLIPS, seed)
        else:
            from data_gen.motions import test_motions

            motions = test_motions()
        for m in motions:
            idx = _spread(np.arange(len(m.poses)))
            deltas = _deltas_from_motion(m.poses[idx], rig, joint_of, to_canon)
            worlds.append(rig.joint_world_from_rotations(deltas))
            labels += [m.name] * len(idx)
        return np.concatenate(worlds), labels, f"the kit's {split} motions"
    return None, [], "no clips"


def _spread(t: np.ndarray) -> np.ndarray:
    if len(t) <= MAX_CLIP_FRAMES:
        return t
    return t[np.linspace(0, len(t) - 1, MAX_CLIP_FRAMES).round().astype(int)]


def choose_frames(joints: np.ndarray, rest: np.ndarray, n: int, height: float) -> np.ndarray:
    """Farthest-point sampling of frames on their joint positions.

    Parameters
    ----------
    joints : (T, J, 3) posed joint positions (root translation removed); rest : (J, 3).
    n : frames wanted; height : the character's height (distances in heights).

    Returns
    -------
    (n',) int64 frame indices (``n' <= n``), the first the farthest from rest; frames within
    :data:`NEAR_REST` of the rest are never chosen.
    """
    d_rest = np.linalg.norm(joints - rest[None], axis=-1).max(axis=1) / height
    ok = np.flatnonzero(d_rest > NEAR_REST)
    if not len(ok):
        return np.zeros(0, dtype=np.int64)
    flat = joints[ok].reshape(len(ok), -1) / height
    chosen = [int(np.argmax(d_rest[ok]))]
    dist = np.linalg.norm(flat - flat[chosen[0]], axis=1)
    while len(chosen) < min(n, len(ok)):
        k = int(np.argmax(dist))
        if dist[k] <= 0:
            break
        chosen.append(k)
        dist = np.minimum(dist, np.linalg.norm(flat - flat[k], axis=1))
    return ok[np.asarray(chosen, dtype=np.int64)]


# --------------------------------------------------------------------------------------------------
# One character
# --------------------------------------------------------------------------------------------------


def _own_joints(rmap, rig: RiggedMesh, skel) -> np.ndarray:
    """(K, 3) rest positions (the file's frame) of our joints the rig has a bone for, NaN for the others."""
    out = np.full((skel.num_joints, 3), np.nan)
    for b, j in enumerate(rmap.joint):
        if j is not None:
            out[skel.joint_names.index(j)] = rig.rest_joints[b, :3, 3]
    return out


def build_character(
    entry: dict, split: str, sources: dict[str, dict], n_frames: int, seed: int = 0
) -> dict | None:
    """The benchmark arrays of one asset (see the module docstring), or None without usable frames.

    ``seed`` draws the kit's training motions of a clip-less humanoid of ``real-train`` (unused otherwise).
    """
    path = asset_file(entry)
    if path is None:
        return None
    rig = read_rig(path)
    # The body plan an asset is scored on: its record's ``skeleton`` (a two-legged creature with a tail
    # on ``creature``, a four-legged dragon on ``quadruped``), else its class's.
    skel = get_skeleton(
        entry.get("skeleton", QUADRUPED.name if entry["class"] == "quadruped" else HUMAN.name)
    )
    humanoid = _humanoid(path, rig)
    weights = rig.joint_weights()
    rmap = map_rig(rig.joint_names, rig.parents, skeleton=skel, humanoid=humanoid, weights=weights)
    # The human table's joints are mapped for every biped and the creatures without a skeleton of
    # their own (the pose source); an animal's onto its animal skeleton.
    up, forward = entry.get("up", rig.up), entry.get("forward", rig.forward)
    to_canon = frame_rotation(up, forward)
    # A rig whose sides are named from the viewer gets the character's own sides (its labels and the
    # joints its clips drive).
    rmap, _ = rmap.sides_from_geometry(rig.rest_joints[:, :3, 3], to_canon)
    labels = rmap.labels(weights)
    world, clip_of, how = _candidates(rig, entry, split, sources, rmap.joint, to_canon, seed)
    if world is None:
        return None
    rest_scale = np.abs(np.linalg.det(rig.rest_joints[:, :3, :3])) ** (1 / 3)
    scale = np.abs(np.linalg.det(world[:, :, :3, :3])) ** (1 / 3) / np.maximum(rest_scale, 1e-12)[None]
    used = np.unique(rig.vertex_joints[rig.vertex_weights > 0.05])
    good = np.all((scale[:, used] > SCALE_COLLAPSE) & (scale[:, used] < 1 / SCALE_COLLAPSE), axis=1)
    mapped = np.array([j is not None for j in rmap.joint])
    root = (
        int(np.flatnonzero(np.array([j == "pelvis" for j in rmap.joint]))[0]) if "pelvis" in rmap.joint else 0
    )
    height = float(np.ptp(rig.vertices @ to_canon[1]))
    pos = world[:, :, :3, 3]
    offset = pos[:, root] - rig.rest_joints[root, :3, 3]
    pos = pos - offset[:, None]
    keep = np.flatnonzero(good)
    pick = keep[choose_frames(pos[keep][:, mapped], rig.rest_joints[mapped, :3, 3], n_frames, height)]
    if not len(pick):
        return None
    posed = rig.pose(world[pick]) - offset[pick, None]
    named = mapped.copy()
    mapped &= ~coincident_bones(rmap.joint, rig.rest_joints[:, :3, 3], height)
    turned = mapped | (named & joints_carrying_their_own(rmap.joint, rig.parents, mapped, skel))
    names = tuple(rmap.joint[i] for i in np.flatnonzero(mapped))
    src = pos[pick][:, mapped] @ to_canon.T  # source joints in the canonical axes (facing +Z)
    rest_src = rig.rest_joints[mapped, :3, 3] @ to_canon.T
    rot_src = joint_turns(world[pick][:, turned], rig.rest_joints[turned], to_canon)  # canonical axes
    return {
        "rest": rig.vertices.astype(np.float32),
        "faces": rig.faces.astype(np.int32),
        "labels": labels.astype(np.int16),
        "posed": posed.astype(np.float32),
        "source_joints": src.astype(np.float32),
        "source_rest_joints": rest_src.astype(np.float32),
        "source_rotations": rot_src.astype(np.float32),
        "source_rotation_names": np.array([rmap.joint[i] for i in np.flatnonzero(turned)]),
        "source_names": np.array(names),
        # The rig's own skinning on our skeleton (the oracle a rig of ours is scored against): its
        # weights summed onto our joints, and the rest positions of our joints it has (NaN: none).
        "own_weights": rmap.joint_weights(weights, rig.parents).astype(np.float32),
        "own_joints": _own_joints(rmap, rig, skel).astype(np.float32),
        "frame_clips": np.array([clip_of[i] for i in pick]),
        "skeleton": np.array(skel.name),
        "forward": np.array(forward),
        "up": np.array(up),
        "height": np.array(height),
        "poses_from": np.array(how),
        # A rig with a single bone for some limb cannot tell its segments apart: score whole limbs.
        "coarse_limbs": np.array(
            bool(skel is HUMAN and not {f"lower{a}.{s}" for a in ("arm", "leg") for s in "LR"} <= set(names))
        ),
    }


def _humanoid(path: Path, rig: RiggedMesh) -> dict[str, str] | None:
    """A VRM file's humanoid table, ``bone name -> VRM bone`` (None for other files)."""
    from zptlib.io.gltf_rig import read_gltf_json

    g = read_gltf_json(path)
    ext = g.get("extensions", {})
    nodes = g.get("nodes", [])
    table: dict[str, str] = {}
    if "VRMC_vrm" in ext:
        for bone, v in ext["VRMC_vrm"].get("humanoid", {}).get("humanBones", {}).items():
            if "node" in v:
                table[nodes[v["node"]].get("name", f"node_{v['node']}")] = bone
    elif "VRM" in ext:
        for v in ext["VRM"].get("humanoid", {}).get("humanBones", []):
            if "node" in v and "bone" in v:
                table[nodes[v["node"]].get("name", f"node_{v['node']}")] = v["bone"]
    return table or None


def _file_ref(path: Path) -> str:
    """The asset's path, relative to the repository when it is inside (committed or cached)."""
    p = path.resolve()
    return str(p.relative_to(REPO_ROOT)) if p.is_relative_to(REPO_ROOT) else str(p)


def build_real_set(out_dir: Path, preset: str, seed: int, split: str) -> dict:
    """Write ``<id>.npz`` for every character of a split into ``out_dir``; return the counts."""
    from tqdm.auto import tqdm

    sources = load_sources()
    by_id = {s["id"]: s for s in sources}
    splits = split_of(sources)
    n_frames = REAL_FRAMES[preset_name(preset)]
    ids = sorted(i for i, s in splits.items() if s == split)
    written, skipped = [], []
    index = []
    for i in tqdm(ids, desc=f"real-{split}", unit="character"):
        entry = by_id[i]
        arrays = build_character(entry, split, by_id, n_frames, seed)
        if arrays is None:
            skipped.append(i)
            continue
        np.savez_compressed(out_dir / f"{i}.npz", **arrays)
        written.append(i)
        index.append({
            "id": i, "class": entry["class"], "style": entry.get("style", ""),
            "family": entry.get("style_family", ""), "licence": entry.get("licence", ""),
            "author": entry.get("author", ""), "source": f"{entry.get('repo', '')}@{entry.get('commit', '')[:12]}:{entry.get('path', '')}",
            "frames": int(len(arrays["posed"])), "vertices": int(len(arrays["rest"])),
            "poses_from": str(arrays["poses_from"]), "file": _file_ref(asset_file(entry)),
        })  # fmt: skip
    if skipped:
        print(
            f"[data] real-{split}: {len(skipped)} characters skipped (not on this machine: set ${ASSETS_ENV} "
            f"to a folder holding them, or no usable frames): {', '.join(skipped)}"
        )
    (out_dir / "characters.json").write_text(json.dumps(index, indent=1))
    per_class = {c: sum(1 for r in index if r["class"] == c) for c in CLASSES}
    return {"characters": len(written), "per_class": per_class, "skipped": skipped, "frames": n_frames}
