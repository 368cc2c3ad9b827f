"""Turn-by-turn walking instructions for a route's vertices."""

from __future__ import annotations

import math

import numpy as np

from app.graph.types import NODE_FLOOR, NODE_STAIR

#: heading changes below this are not worth a turn instruction
MIN_TURN_DEG = 25.0
#: legs shorter than this do not get their own "go" instruction
MIN_LEG_M = 2.0


def turn_by_turn(xyz: np.ndarray, kind: np.ndarray, storey: np.ndarray) -> tuple[str, ...]:
    """Walking instructions for a route: "go 12 m", "turn left", "take the stairs up to storey 1", "arrive".

    Parameters
    ----------
    xyz : (k, 3) float64 route vertices; kind : (k,) NODE_FLOOR / NODE_STAIR; storey : (k,) int

    >>> turn_by_turn(np.array([[0.0, 0, 0], [10, 0, 0], [10, 5, 0]]), np.zeros(3, int), np.zeros(3, int))
    ('go 10 m', 'turn left', 'go 5 m', 'arrive')
    """
    steps: list[str] = []
    run_m, pending_deg = 0.0, 0.0
    heading: float | None = None
    # plain floats: a route has a few dozen vertices, and numpy scalars cost more than the arithmetic
    xyz, kind, storey = np.asarray(xyz).tolist(), np.asarray(kind).tolist(), np.asarray(storey).tolist()
    i = 0
    while i < len(xyz) - 1:
        if kind[i] == NODE_STAIR or kind[i + 1] == NODE_STAIR:
            j = i + 1
            while j < len(xyz) - 1 and (kind[j] == NODE_STAIR or kind[j + 1] == NODE_STAIR):
                j += 1
            if run_m > 0:
                steps.append(f"go {max(1, round(run_m))} m")
            run_m, heading, pending_deg = 0.0, None, 0.0
            direction = "up" if xyz[j][2] > xyz[i][2] else "down"
            arrival = f" to storey {int(storey[j])}" if kind[j] == NODE_FLOOR else ""
            steps.append(f"take the stairs {direction}{arrival}")
            i = j
            continue
        dx, dy = xyz[i + 1][0] - xyz[i][0], xyz[i + 1][1] - xyz[i][1]
        length = math.hypot(dx, dy)
        if length < 1e-9:  # a query point on its node centre
            i += 1
            continue
        new_heading = math.degrees(math.atan2(dy, dx))
        if heading is not None:
            pending_deg += (new_heading - heading + 180.0) % 360.0 - 180.0
        heading = new_heading
        # short legs (rounding a corner in two vertices) fold their turn into the next long leg
        if length >= MIN_LEG_M:
            if abs(pending_deg) >= MIN_TURN_DEG and run_m > 0:
                side = "left" if pending_deg > 0 else "right"
                how = "slightly " if abs(pending_deg) < 45 else "sharply " if abs(pending_deg) > 135 else ""
                steps += [f"go {max(1, round(run_m))} m", f"turn {how}{side}"]
                run_m = 0.0
            pending_deg = 0.0
        run_m += length
        i += 1
    if run_m > 0:
        steps.append(f"go {max(1, round(run_m))} m")
    steps.append("arrive")
    return tuple(steps)
