"""The canonical frame of the kit, and the one conversion from Anny's native frame.

Canonical frame: metres, Y up, the character faces +Z, its left hand points to +X, its feet rest on
``y = 0`` and its rest pose is a T-pose. Every loader converts into this frame and every writer
converts back.

Anny's native frame, measured on the default body: Z up, origin at the pelvis, face towards -Y,
left side towards +X. So ``(x, y, z)_anny -> (x, z, -y)_canonical``, a proper rotation (det +1).
"""

from __future__ import annotations

import numpy as np

#: Rotation taking Anny's native axes to the canonical axes: ``p_canonical = ANNY_TO_CANONICAL @ p_anny``.
ANNY_TO_CANONICAL = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

UP = np.array([0.0, 1.0, 0.0])
FORWARD = np.array([0.0, 0.0, 1.0])
LEFT = np.array([1.0, 0.0, 0.0])


def anny_to_canonical(points: np.ndarray) -> np.ndarray:
    """Rotate points from Anny's native frame into the canonical axes (no translation).

    Parameters
    ----------
    points : (..., 3) float array in Anny's frame (metres).

    Returns
    -------
    (..., 3) float array, same dtype, in canonical axes.
    """
    points = np.asarray(points)
    return points @ ANNY_TO_CANONICAL.T.astype(points.dtype)


def ground_offset(vertices: np.ndarray, root: np.ndarray) -> np.ndarray:
    """Translation that puts the lowest vertex on ``y = 0`` and the root joint on the Y axis.

    Parameters
    ----------
    vertices : (V, 3) float array in canonical axes.
    root : (3,) root joint position in canonical axes.

    Returns
    -------
    (3,) translation to add to every point.
    """
    return np.array([-root[0], -vertices[:, 1].min(), -root[2]], dtype=vertices.dtype)


def axes_to_canonical(up: str, forward: str) -> np.ndarray:
    """Rotation taking a file's axes to the canonical ones: ``p_canonical = R @ p_file``.

    Parameters
    ----------
    up, forward : the file's up and forward axes, ``"+y"``, ``"-z"``, ``"+x"``... (perpendicular).

    Returns
    -------
    (3, 3) float64 proper rotation with ``R @ up = +Y`` and ``R @ forward = +Z`` (rows: left, up, forward).
    """

    def axis(a: str) -> np.ndarray:
        if len(a) != 2 or a[0] not in "+-" or a[1] not in "xyz":
            raise ValueError(f"an axis is +x, -x, +y, -y, +z or -z, got {a!r}")
        v = np.zeros(3)
        v["xyz".index(a[1])] = 1.0 if a[0] == "+" else -1.0
        return v

    u, f = axis(up), axis(forward)
    if abs(float(u @ f)) > 0:
        raise ValueError(f"up {up} and forward {forward} are not perpendicular")
    return np.stack([np.cross(u, f), u, f])
