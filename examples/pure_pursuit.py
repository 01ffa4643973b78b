"""A pure-pursuit tracker for khepera-mj, written against the plug-in protocol only.

Run it from this folder (the command puts the working directory on the import path):

    khepera-mj run paper-tracking --tracker pure_pursuit:PurePursuit
"""

import math

WHEEL_BASE_M = 0.1054  # the Khepera IV's distance between the wheels


class PurePursuit:
    """Steers on the arc through a carrot point ahead of the reference (Coulter, 1992).

    The carrot is ``lookahead_m`` ahead of the reference point along the reference heading;
    the speed is the reference's, corrected by the along-track error. At (almost) zero speed
    the robot turns in place towards the carrot instead.
    """

    def __init__(self, lookahead_m=0.12, speed_gain_per_s=1.5, turn_gain_per_s=2.0):
        self.lookahead_m = lookahead_m
        self.speed_gain_per_s = speed_gain_per_s
        self.turn_gain_per_s = turn_gain_per_s

    def reset(self):
        """Nothing to forget: pure pursuit has no internal state."""

    def __call__(self, pose, reference, dt_s):
        """Left and right wheel speeds (m/s) for the robot at ``pose`` (x, y, heading)."""
        x, y, heading = pose[0], pose[1], pose[2]
        cos_h, sin_h = math.cos(heading), math.sin(heading)
        # The carrot and the reference point in the robot's frame (x forward, y left).
        cx = reference.x_m + self.lookahead_m * math.cos(reference.heading_rad) - x
        cy = reference.y_m + self.lookahead_m * math.sin(reference.heading_rad) - y
        ahead, left = cos_h * cx + sin_h * cy, -sin_h * cx + cos_h * cy
        along = cos_h * (reference.x_m - x) + sin_h * (reference.y_m - y)
        bearing = math.atan2(left, ahead)
        distance = max(math.hypot(ahead, left), 1e-6)
        v = max(0.0, reference.v_mps + self.speed_gain_per_s * along)
        # Moving: v times the pure-pursuit curvature; at rest: turn in place towards the carrot.
        moving = v > 1e-3
        w = v * 2.0 * math.sin(bearing) / distance if moving else self.turn_gain_per_s * bearing
        half = 0.5 * WHEEL_BASE_M * w
        return v - half, v + half
