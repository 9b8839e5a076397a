"""The rest pose of an unrigged character: how far its arms hang, and the pose that raises them.

The method works from a T-pose rest (:mod:`zptlib.core.frame`): the pose module predicts the offset from
a T-pose to the target pose, so a character modelled in an A-pose (arms about 45 degrees down, as
many game characters are) keeps that droop in every pose (measured on A-posed ``stylized-val``
characters: docs/design_notes.md, "A-pose rest").

- :func:`arm_angles`: each arm's angle below the horizontal, the principal axis of its upper-arm,
  forearm and hand vertices (the predicted parts);
- :func:`raise_arms_pose`: the pose that raises each upper arm by a given angle about the shoulder,
  in the skeleton's own joint conventions, for the pose module to apply to the A-pose mesh.

:func:`zptlib.pipeline.transfer.prepare_character` uses both (``TransferConfig.rest_pose="auto"``): when both
arms hang at least :data:`A_POSE_MIN_DEG` down, it deforms the rest mesh by the pose module to a
T-pose first, then fits and poses that; a T-pose character is left as it is. The measurements:
docs/design_notes.md, "A-pose rest", and ``docs/robustness.md``.
"""

from __future__ import annotations

import numpy as np

from zptlib.core.pose import euler_to_axis_angle
from zptlib.core.skeleton import HUMAN

__all__ = ["A_POSE_MIN_DEG", "T_POSE_ARM_DEG", "arm_angles", "raise_arms_pose"]

#: Both arms at least this far below the horizontal read as an A-pose rest; the smaller of the two
#: is compared. Between what T-posed and A-posed validation characters read (docs/design_notes.md,
#: "A-pose rest").
A_POSE_MIN_DEG = 25.0
#: What :func:`arm_angles` reads on a T-pose (the hands and the shoulder's bulk tilt the axis): the
#: median over T-pose ``stylized-val`` characters. The arms are raised to this reading, not to 0.
T_POSE_ARM_DEG = 5.0
#: Fewer labelled arm vertices than this on a side: no angle (NaN).
MIN_ARM_VERTICES = 10


def arm_angles(vertices, labels) -> tuple[float, float]:
    """Angle of each arm below the horizontal, in degrees: (left, right).

    The direction is the principal axis of the arm's upper-arm, forearm and hand vertices, turned
    to point away from the body (left arm towards +X in the canonical frame); 0 is a T-pose arm, 90
    an arm straight down, negative an arm above the horizontal.

    Parameters
    ----------
    vertices : (V, 3) float rest vertices in the canonical frame (Y up, the character's left
        towards +X).
    labels : (V,) int part label of every vertex (:data:`zptlib.core.skeleton.HUMAN` parts).

    Returns
    -------
    (left, right) float degrees, NaN for a side with fewer than :data:`MIN_ARM_VERTICES` labelled
    vertices.
    """
    v = np.asarray(vertices, dtype=np.float64)
    lab = np.asarray(labels)
    if v.ndim != 2 or v.shape[1] != 3 or lab.shape != (len(v),):
        raise ValueError(f"vertices must be (V, 3) and labels (V,), got {v.shape} and {lab.shape}")
    out = []
    for side, outward in (("L", 1.0), ("R", -1.0)):
        arm = np.isin(lab, [HUMAN.part_index(f"{p}.{side}") for p in ("upperarm", "forearm", "hand")])
        if arm.sum() < MIN_ARM_VERTICES:
            out.append(float("nan"))
            continue
        p = v[arm] - v[arm].mean(0)
        d = np.linalg.svd(p, full_matrices=False)[2][0]
        if d[0] * outward < 0:
            d = -d
        out.append(float(np.degrees(np.arctan2(-d[1], abs(d[0])))))
    return out[0], out[1]


def raise_arms_pose(left_deg: float, right_deg: float) -> np.ndarray:
    """The pose raising the left and right upper arms by the given angles (degrees) about the
    shoulder, every other joint at rest: ``(1, 21, 3) float32`` axis-angle.

    A positive angle raises the arm (a T-pose arm rises above the horizontal), a negative one
    lowers it; the right arm mirrors the left (:attr:`zptlib.core.skeleton.Skeleton.euler_mirror_sign`).
    """
    e = np.zeros((1, HUMAN.num_joints, 3))
    for side, deg in (("L", left_deg), ("R", right_deg)):
        if not np.isfinite(deg):
            raise ValueError(f"the {side} arm's angle must be finite, got {deg}")
        j = HUMAN.joint_index(f"upperarm.{side}")
        k = HUMAN.limits[j].seq.index("Z")
        e[0, j, k] = deg * HUMAN.euler_mirror_sign[j][k]
    return euler_to_axis_angle(e).astype(np.float32)
