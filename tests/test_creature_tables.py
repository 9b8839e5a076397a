"""zptlib.evaluation.creature_tables: the creature table's poses and its rows' plumbing (issue (W))."""

from __future__ import annotations

import numpy as np
import pytest

from zptlib.core.creature import CLIPS, average_creature, creature_test_poses
from zptlib.evaluation import creature_tables as CT
from zptlib.evaluation.quadruped_tables import QuadrupedEvalConfig, evaluate_quadrupeds


def test_evaluation_poses_are_evenly_spaced_clip_frames_then_sampled_ones():
    p = CT.evaluation_poses(2, 3)
    assert len(p) == 2 * len(CLIPS) + 3
    assert list(p.source[: 2 * len(CLIPS)]) == [c for c in CLIPS for _ in range(2)]
    assert list(p.source[-3:]) == ["sampled"] * 3
    t = creature_test_poses()
    walk = np.sort(t.frame[t.source == "walk"])
    assert p.frame[0] == walk[int(0.5 * len(walk) / 2)] and p.frame[1] == walk[int(1.5 * len(walk) / 2)]
    with pytest.raises(ValueError, match="frames_per_clip"):
        CT.evaluation_poses(0)


def test_the_rows_on_the_average_creature_itself():
    # Skinning transfer from the average creature onto itself is its own rig up to the transfer's
    # weight smoothing (a fraction of a millimetre); doing nothing is the poses' own displacement.
    a = average_creature()
    poses = CT.evaluation_poses(1, 1)
    ev = evaluate_quadrupeds(
        [a], poses, avatar=a, config=QuadrupedEvalConfig(methods=("nothing", "skinning"))
    )
    skin, nothing = ev.results["skinning"][0], ev.results["nothing"][0]
    assert skin.pmd_cm < 0.1 and skin.els > 0.95
    assert nothing.pmd_cm > 5.0
    # A quadruped's module on a creature is refused, as a creature among quadrupeds is.
    from zptlib.core.quadruped import average_quadruped

    with pytest.raises(ValueError, match="not on the creature skeleton"):
        evaluate_quadrupeds(
            [average_quadruped()], poses, avatar=a, config=QuadrupedEvalConfig(methods=("nothing",))
        )


def test_configs_and_row_labels():
    assert set(CT.CONFIGS) == {"fast", "full"} and CT.CONFIGS["fast"].preset == "fast"
    assert list(CT.ROW_LABELS) == ["nothing", "skinning", "part_level", "ours_no_ttt", "ours"]
