"""Assertions on characters shared by the generator tests."""

from __future__ import annotations

import numpy as np


def assert_same_character(a, b) -> None:
    """Two characters are the same: every array equal to the bit, and the same meta."""
    for key in ("vertices", "faces", "weights", "joints"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    assert a.meta == b.meta
