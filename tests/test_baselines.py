"""Tests of zptlib/baselines.py."""

import numpy as np
import pytest


def test_nearest_point_parts_labels_the_reference_itself():
    from zptlib.baselines import nearest_point_parts, reference_human

    ref = reference_human()
    res = nearest_point_parts(ref.vertices * 1.3)  # a scaled copy stands on the same ground
    assert res.scale == pytest.approx(1.3)
    assert (res.labels == ref.part_labels()).mean() > 0.999
    with pytest.raises(ValueError):
        nearest_point_parts(np.zeros((5, 2)))
