"""The room's centre from its walls (the original ``estimate_center_from_walls``).

Lines split into two families, along and across the longest one; in each family the
outermost two (smallest and largest offset) are taken as opposite walls, and the
two mid-lines cross at the centre, in the robot frame. Needs a pair in each family.
"""

from __future__ import annotations

import math

import numpy as np

from services.perception.lines import Segment

FAMILY_TOL_RAD = 0.2


def room_centre(lines: list[Segment]) -> np.ndarray | None:
    """``(2,)`` robot-frame centre, or None without two walls in each direction."""
    if len(lines) < 3:
        return None
    main = max(lines, key=lambda s: s.length_m).direction
    across = np.array([-main[1], main[0]])
    mids = []
    for normal in (across, main):  # lines along main have normal `across`, and so on
        offsets = [float(s.centre @ normal) for s in lines
                   if abs(float(s.normal @ normal)) > math.cos(FAMILY_TOL_RAD)]
        if len(offsets) < 2:
            return None
        mids.append((normal, (min(offsets) + max(offsets)) / 2))
    (n1, c1), (n2, c2) = mids
    return np.linalg.solve(np.vstack([n1, n2]), np.array([c1, c2]))
