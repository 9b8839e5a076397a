"""zpt-kit: a CPU re-implementation of "Zero-shot Pose Transfer for Unrigged Stylized 3D Characters".

The library is thin: pure tensor / numpy functions (geometry, losses, metrics) live apart from the
``nn.Module``s, and every fact (canonical frame, skeleton, parts table, presets) has one home:

- :mod:`zptlib.frame`     canonical frame and the conversion from Anny's native frame
- :mod:`zptlib.skeleton`  posed body bones, the Anny-bone map, the parts table, joint limits
- :mod:`zptlib.character` the :class:`~zptlib.character.Character` container (rest mesh + rig)
- :mod:`zptlib.lbs`       forward kinematics and linear blend skinning
- :mod:`zptlib.pose`      pose sampling inside the joint limits, posing characters
- :mod:`zptlib.sampling`  surface samples, occupancy query points, winding-number occupancy
- :mod:`zptlib.viz`       the single 3D plot helper
"""

from pathlib import Path

__version__ = "0.1.0"

#: Repository root (notebooks and scripts resolve ``data/``, ``checkpoints/`` ... from here).
REPO_ROOT = Path(__file__).resolve().parent.parent
