"""Step 1, read and check: the target read with its file format's frame (:func:`read_target`), the
frame from the evidence (:func:`frame_from_evidence`), the biped check (:func:`check_biped`) and
where an unrigged character's root stands (:func:`estimate_root`)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from zptlib.pipeline.config import PreparedCharacter, TransferConfig


#: Height band (fractions of the height) whose surface median is the root's (x, z): the legs and
#: hips. Measured on stylized-val and stylized-train (60 characters each): 1.1 % of the height
#: off the rig's root on average (5 % at worst) against 4 % (26 % with a tail or a cape) for the
#: bounding-box centre.
ROOT_BAND = (0.05, 0.6)


# Thresholds of :func:`check_biped`, measured on the canonical meshes of stylized-val (24),
# stylized-train (600), stylized-test (28) and the humans (40): 692 bipeds, none rejected, against a
# box, a ball, a torus, a capsule, a table, a tree and two box quadrupeds, all rejected
# (docs/robustness.md):
#: top-bottom asymmetry (:func:`zptlib.io.meshio.asymmetry` along up) below which there is no top
#: unlike the bottom; bipeds 0.53 and up, the box, ball, torus and capsule 0.15 to 0.17.
BIPED_MIN_TOP_BOTTOM = 0.35


#: largest share of the lowest 5 % of the surface within 3 % of the height of the legs' centre
#: line (the gap between two feet); bipeds at most 0.005, the one-base shapes 0.09 to 0.29.
BIPED_MAX_FOOT_CENTRE = 0.02


#: largest sideways offset (fraction of the height) of the top 10 % of the surface from the legs'
#: centre; bipeds (a head above the hips) at most 0.021, the quadrupeds 0.095 and 0.66.
BIPED_MAX_HEAD_OFFSET = 0.05


#: The top bands (fractions of the height) whose surface median is the head's sideways place; the
#: smaller offset counts. With the top 10 % alone a rabbit's tilted ears (0.050) refused a real
#: character (``real-test``); with the top 20 % as well every humanoid of the real suite is at most
#: 0.025 and its quadrupeds at least 0.18.
HEAD_BANDS = (0.9, 0.8)


#: :func:`frame_from_evidence` overrules a file convention whose forward axis is this much more
#: mirror-symmetric than its left-right axis. On the real suite's 33 characters, in their true
#: frames, the left-right axis scores 0.07 to 0.28 and the forward axis 0.32 to 0.88: a character
#: drawn facing sideways swaps them.
CONVENTION_MIRROR_SHARE = 0.5


#: A horizontal body on two legs (a dinosaur, a bird, a dragon), which the human modules cannot pose:
#: the torso band (:data:`TORSO_BAND` of the height) deeper than this share of the height (1st to
#: 99th percentile along forward), or the top (:data:`HEAD_BANDS`) further forward of the legs than
#: :data:`BIPED_MAX_HEAD_FORWARD`. On real-val the humanoids' torsos are at most 0.59 deep (a
#: big-headed chibi) and the creatures' at least 1.11; the humanoids' heads at most 0.047 forward
#: (synthetic sets: 0.040), the creatures' up to 0.20.
BIPED_MAX_TORSO_DEPTH = 0.8


BIPED_MAX_HEAD_FORWARD = 0.1


TORSO_BAND = (0.4, 0.8)


def read_target(target) -> tuple[np.ndarray, np.ndarray, list[str], tuple[str, str] | None]:
    """``(vertices, faces, notes, convention)`` of a target (the file format's frame, or None)."""
    from zptlib.io import meshio

    if isinstance(target, tuple) and len(target) == 2:
        v_in, f_in = (np.asarray(a) for a in target)
        meshio.check_geometry(np.asarray(v_in, dtype=np.float64), np.asarray(f_in), "mesh")
        return np.asarray(v_in, dtype=np.float64), np.asarray(f_in, dtype=np.int64), [], None
    loaded = meshio.load_mesh(target)
    return loaded.vertices, loaded.faces, list(loaded.notes), loaded.convention


def axes_of(normalisation) -> tuple[str, str]:
    """``(up, forward)`` names of a :class:`~zptlib.io.meshio.Normalisation`."""
    return normalisation.up, normalisation.forward


def frame_from_evidence(
    config: TransferConfig, convention, detect, mirror=None
) -> tuple[TransferConfig, list[str]]:
    """Up and forward from the evidence, in order: the user's ``up`` / ``forward``, the file format's
    convention (glTF: +Y up, facing +Z), then the geometric detector; the convention is checked
    against the detector and a note says when they disagree.

    One check can overrule the convention: a character is mirror-symmetric about its left-right axis,
    so when the convention's forward axis is far more symmetric than its left-right axis
    (asymmetry under :data:`CONVENTION_MIRROR_SHARE` of it) the file was drawn facing sideways (a
    glTF exported facing +X), and the detector's forward is taken when it agrees on up and lies on
    the convention's left-right axis.

    Parameters
    ----------
    config : the settings (``"auto"`` axes are decided here).
    convention : ``(up, forward)`` of :attr:`zptlib.io.meshio.LoadedMesh.convention`, or None.
    detect : a callable returning the detector's ``(up, forward)`` names for the mesh.
    mirror : None, or a callable returning the ``(3,)`` mirror asymmetries of the file's x, y, z
        axes (:func:`zptlib.io.meshio.mirror_asymmetry`).

    Returns
    -------
    ``(config, notes)`` with the axes that the convention fixed.
    """
    if convention is None or (config.up != "auto" and config.forward != "auto"):
        return config, []
    up = config.up if config.up != "auto" else convention[0]
    forward = config.forward if config.forward != "auto" else convention[1]
    notes = []
    try:
        d_up, d_fw = detect()
    except ValueError:
        d_up, d_fw = None, None
    if config.forward == "auto" and mirror is not None and up[1] != forward[1]:
        asym = np.asarray(mirror(), dtype=np.float64)
        fw_ax = "xyz".index(forward[1])
        lr_ax = 3 - fw_ax - "xyz".index(up[1])
        if asym[fw_ax] < CONVENTION_MIRROR_SHARE * asym[lr_ax]:
            if d_up == up and d_fw is not None and d_fw[1] == "xyz"[lr_ax]:
                notes.append(
                    f"the file format says forward {forward}, but the character is mirror-symmetric about "
                    f"{forward[1]} (asymmetry {asym[fw_ax]:.2f} against {asym[lr_ax]:.2f} along "
                    f"{'xyz'[lr_ax]}): it faces {d_fw}, as the geometry says (--forward overrides)"
                )
                forward = d_fw
            else:
                notes.append(
                    f"the character is mirror-symmetric about the file's forward axis {forward[1]}: the file "
                    "may face sideways; pass --forward if the result faces the wrong way"
                )
    if (d_up, d_fw) != (up, forward) and d_up is not None:
        notes.append(
            f"the file format says up {up}, forward {forward}; the geometry suggests up {d_up}, forward "
            f"{d_fw}: the format's convention is used (--up / --forward override)"
        )
    return replace(config, up=up, forward=forward), notes


def estimate_root(vertices: np.ndarray, faces: np.ndarray, *, n: int = 20_000, seed: int = 0) -> np.ndarray:
    """Where the root joint of an unrigged canonical character stands: ``(x, z)`` metres.

    The median of surface samples in the :data:`ROOT_BAND` height band (legs and hips): robust to a
    tail, a cape, a sword or a big belly that pull the bounding-box centre away from the hips.

    Parameters
    ----------
    vertices : (V, 3) float canonical vertices (Y up, feet on y = 0).
    faces : (F, 3) int.

    Returns
    -------
    (2,) float64 the root's x and z.
    """
    from zptlib.core.sampling import sample_surface

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    s = sample_surface(v, f, n, seed=seed)
    p = np.asarray(s.points(v, f))
    h = float(v[:, 1].max() - v[:, 1].min())
    y = p[:, 1] - v[:, 1].min()
    band = (y > ROOT_BAND[0] * h) & (y < ROOT_BAND[1] * h)
    if band.sum() < 10:  # no surface in the band (a floating head?): fall back to all samples
        band = np.ones(len(p), dtype=bool)
    return np.median(p[band][:, [0, 2]], axis=0)


@dataclass
class BipedCheck:
    """Result of :func:`check_biped`: four cues of a standing biped in the canonical frame.

    Attributes
    ----------
    top_bottom : asymmetry in [0, 1] of the surface along up (a head is unlike two feet).
    foot_centre : share of the lowest 5 % of the surface within 3 % of the height of the legs'
        centre line (0 when two feet stand apart).
    head_offset : sideways distance of the top 10 % of the surface from the legs' centre, as a
        fraction of the height (a head is above the hips).
    head_forward : the same distance along forward (a horizontal body's head is in front of its legs).
    torso_depth : front-back extent of the :data:`TORSO_BAND` surface (1st to 99th percentile) as a
        fraction of the height (a horizontal body with a tail is deeper than tall).
    problems : why the mesh does not look like a biped (empty if it does).
    """

    top_bottom: float
    foot_centre: float
    head_offset: float
    head_forward: float = 0.0
    torso_depth: float = 0.0
    problems: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def is_biped(self) -> bool:
        """No problem found."""
        return not self.problems


def check_biped(mesh, *, raise_error: bool = True) -> BipedCheck:
    """Does a canonical mesh look like a standing biped character (T- or A-pose, feet apart)?

    The pose module moves a biped's 17 parts; a box, a ball or a quadruped gets a shape code and
    parts all the same, and a silent, meaningless result. Four cues, thresholds measured on 692
    bipeds and 8 non-characters (see the ``BIPED_*`` constants and docs/robustness.md):

    1. a top unlike the bottom (:data:`BIPED_MIN_TOP_BOTTOM`): rejects boxes, balls, rings;
    2. a gap between two feet (:data:`BIPED_MAX_FOOT_CENTRE`): one base (a pedestal, a trunk, or
       a long robe down to the floor); alone, only a warning (a wizard in a robe is a character),
       with another cue a problem;
    3. the top above the legs (:data:`BIPED_MAX_HEAD_OFFSET`, over the top bands of
       :data:`HEAD_BANDS`): rejects horizontal bodies, whose length the frame detection takes for
       the arm span (a quadruped's head is at one end);
    4. an upright torso (:data:`BIPED_MAX_TORSO_DEPTH`, :data:`BIPED_MAX_HEAD_FORWARD`): rejects a
       horizontal body on two legs with a tail (a dinosaur, a bird), whose head is ahead of its legs.

    Parameters
    ----------
    mesh : a :class:`PreparedCharacter`, a :class:`~zptlib.io.meshio.CanonicalMesh` or a
        ``(vertices (V, 3), faces (F, 3))`` pair in the canonical frame (Y up, X left-right).
    raise_error : raise when a cue fails (else return the result with its ``problems``).

    Returns
    -------
    :class:`BipedCheck`.

    Raises
    ------
    ValueError
        With ``raise_error``, naming the failed cues and the way to go on anyway
        (``TransferConfig(force_biped=True)``, ``--force-biped``).
    """
    from zptlib.io import meshio

    if isinstance(mesh, PreparedCharacter):
        v, f = mesh.canonical, mesh.faces
    elif isinstance(mesh, tuple):
        v, f = mesh
    else:
        v, f = mesh.vertices, mesh.faces
    v, f = np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)
    p = meshio.surface_samples(v, f)
    h = max(float(np.ptp(v[:, 1])), 1e-300)
    y = (p[:, 1] - v[:, 1].min()) / h
    legs = p[(y > ROOT_BAND[0]) & (y < ROOT_BAND[1])]
    centre = float(np.median((legs if len(legs) else p)[:, 0]))
    feet = p[y <= 0.05]
    # The top 10 % and the top 20 %: a head with ears, a hat or horns to one side (a rabbit's
    # ear) is off the legs in the first and not in the second; a horizontal body in both.
    offsets = [abs(float(np.median(p[y >= b][:, 0])) - centre) / h for b in HEAD_BANDS if (y >= b).any()]
    centre_z = float(np.median((legs if len(legs) else p)[:, 2]))
    ahead = [abs(float(np.median(p[y >= b][:, 2])) - centre_z) / h for b in HEAD_BANDS if (y >= b).any()]
    torso = p[(y > TORSO_BAND[0]) & (y < TORSO_BAND[1])][:, 2]
    check = BipedCheck(
        top_bottom=meshio.asymmetry(p, 1),
        foot_centre=float(np.mean(np.abs(feet[:, 0] - centre) < 0.03 * h)) if len(feet) else 1.0,
        head_offset=min(offsets) if offsets else 0.0,
        head_forward=min(ahead) if ahead else 0.0,
        torso_depth=float(np.ptp(np.quantile(torso, [0.01, 0.99]))) / h if len(torso) > 10 else 0.0,
    )
    if check.top_bottom < BIPED_MIN_TOP_BOTTOM:
        check.problems.append(
            f"its top is like its bottom (asymmetry {check.top_bottom:.2f} < {BIPED_MIN_TOP_BOTTOM}): "
            "a box, a ball or a ring?"
        )
    if check.head_offset > BIPED_MAX_HEAD_OFFSET:
        check.problems.append(
            f"its top is {check.head_offset:.2f} heights to the side of its legs, not above them: "
            "a horizontal body, a quadruped?"
        )
    if check.torso_depth > BIPED_MAX_TORSO_DEPTH or check.head_forward > BIPED_MAX_HEAD_FORWARD:
        check.problems.append(
            f"its body is horizontal: {check.torso_depth:.2f} heights deep at the torso (a standing "
            f"humanoid: under {BIPED_MAX_TORSO_DEPTH}) and its top {check.head_forward:.2f} heights ahead of "
            "its legs: a two-legged creature with a tail (a dinosaur, a bird)? The human modules cannot "
            "pose it; pass --skeleton creature (--skeleton auto detects it), or --skeleton quadruped if it "
            "stands on four legs"
        )
    if check.foot_centre > BIPED_MAX_FOOT_CENTRE:
        feet_msg = (
            f"no gap between two feet ({check.foot_centre:.0%} of its lowest surface is on the centre "
            "line): one base, a pedestal or a robe to the floor?"
        )
        # One base alone is also a long robe or dress: a character to pose, whose legs the robe hides.
        (check.problems if check.problems else check.warnings).append(feet_msg)
    if check.problems and raise_error:
        raise ValueError(
            "the mesh does not look like a standing biped character: " + "; ".join(check.problems)
            + "; pass --force-biped (TransferConfig(force_biped=True)) to pose it anyway"
        )  # fmt: skip
    return check
