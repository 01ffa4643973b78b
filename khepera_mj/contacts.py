"""Contact events between the robot and the world (walls, obstacles; not the floor).

A *contact event* is a (robot geom, other geom) pair that touches now and did not touch at the
previous check, read from MuJoCo's contact list once per control period. Each event is of one
of two kinds, by what the robot did at its onset: *at fault* when the robot's centre moved
towards the contact point faster than :data:`AT_FAULT_MPS`, *passive* when it stood still or
moved away (it was hit). MuJoCo's collision
pipeline can miss a shallow corner contact of the shell cylinder with a box (seen with mujoco
4.0.1: ``mj_geomDistance`` -3.1 mm, ``mj_collision`` nothing), so the body overlapping an
obstacle's footprint with no contact listed counts as one event too, once per overlap.
"""

from __future__ import annotations

import numpy as np

#: An event is at fault when, at its onset, the robot moves towards the contact faster (m/s).
AT_FAULT_MPS = 0.02


class ContactCounter:
    """Counts contact events of one robot, one :meth:`update` per control period.

    Args:
        robot_geoms: The robot's MJCF geom elements (every one of them).
        floor_geom: The floor's MJCF geom element, whose contacts never count.

    Attributes:
        events: Contact events since the last :meth:`reset`...
        at_fault: ...of which the robot drove into (see the module docstring)...
        passive: ...and those in which it was at rest or moving away.
    """

    def __init__(self, robot_geoms, floor_geom) -> None:
        self._robot_geoms = list(robot_geoms)
        self._floor_geom = floor_geom
        self.reset()

    def reset(self) -> None:
        """Forgets every contact: the next touch is a new event. Call at each episode start."""
        self.events = 0
        self.at_fault = 0
        self.passive = 0
        self._pairs: set[tuple[int, int]] = set()
        self._overlapping = False  # the body overlapped an obstacle's footprint last period
        self._is_robot_geom: np.ndarray | None = None  # looked up on the episode's physics

    def update(
        self,
        physics,
        clearance_m: float,
        robot_xy_m=None,
        robot_velocity_mps=None,
        nearest_xy_m=None,
    ) -> int:
        """The contact events that began since the previous call.

        Args:
            physics: The episode's physics, after the period's physics steps.
            clearance_m: The body's distance to the nearest obstacle surface now (m), negative
                where it overlaps an obstacle's footprint.
            robot_xy_m: The robot's centre (2,), world frame (m)...
            robot_velocity_mps: ...and its velocity (2,), world frame (m/s): they classify
                each new event (``None``: every event counts as at fault).
            nearest_xy_m: The nearest obstacle surface point (2,), for an overlap the
                contact list missed (``None``: that event counts as at fault).

        Returns:
            The number of new events (also added to :attr:`events`).
        """
        points = self._new_pairs(physics)
        new = len(points)
        overlapping = clearance_m < 0.0
        if overlapping and not self._overlapping and not self._pairs:
            new += 1  # an overlap the contact list missed (see the module docstring)
            self.events += 1
            points.append(None if nearest_xy_m is None else np.asarray(nearest_xy_m, float))
        self._overlapping = overlapping
        for point in points:
            if self._towards(point, robot_xy_m, robot_velocity_mps) > AT_FAULT_MPS:
                self.at_fault += 1
            else:
                self.passive += 1
        return new

    @staticmethod
    def _towards(point, robot_xy_m, robot_velocity_mps) -> float:
        """The robot's speed towards ``point`` (m/s); inf when it cannot be told."""
        if point is None or robot_xy_m is None or robot_velocity_mps is None:
            return np.inf
        direction = np.asarray(point, float)[:2] - np.asarray(robot_xy_m, float)[:2]
        norm = float(np.hypot(*direction))
        if norm < 1e-9:
            return np.inf
        return float(np.asarray(robot_velocity_mps, float)[:2] @ direction) / norm

    def _new_pairs(self, physics) -> list[np.ndarray]:
        """Counts contact pairs (robot geom, non-floor geom) that were not touching before;
        returns a contact point (3,) of each new one."""
        if self._is_robot_geom is None:
            ids = [physics.bind(g).element_id for g in self._robot_geoms]
            self._is_robot_geom = np.zeros(physics.model.ngeom, dtype=bool)
            self._is_robot_geom[ids] = True
            self._robot_ids = frozenset(int(i) for i in ids)
            self._floor_id = int(physics.bind(self._floor_geom).element_id)
        data = physics.data.ptr
        ncon = data.ncon
        if ncon == 0:
            self._pairs = set()
            return []
        # A handful of contacts (the wheels and casters on the floor, mostly): plain ints.
        contact = data.contact
        robot, floor = self._robot_ids, self._floor_id
        first: dict[tuple[int, int], int] = {}
        for k, (a, b) in enumerate(contact.geom[:ncon].tolist()):  # each (geom1, geom2)
            in_a, in_b = a in robot, b in robot
            if in_a != in_b and (b if in_a else a) != floor:
                first.setdefault((a, b), k)
        if not first and not self._pairs:  # the wheels and casters on the floor only
            return []
        new = [contact.pos[first[pair]].copy() for pair in sorted(set(first) - self._pairs)]
        self._pairs = set(first)
        self.events += len(new)
        return new
