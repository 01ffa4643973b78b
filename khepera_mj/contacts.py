"""Contact events between the robot and the world (walls, obstacles; not the floor).

A *contact event* is a (robot geom, other geom) pair that touches now and did not touch at the
previous check, read from MuJoCo's contact list once per control period. MuJoCo's collision
pipeline can miss a shallow corner contact of the shell cylinder with a box (seen with mujoco
4.0.1: ``mj_geomDistance`` -3.1 mm, ``mj_collision`` nothing), so the body overlapping an
obstacle's footprint with no contact listed counts as one event too, once per overlap.
"""

from __future__ import annotations

import numpy as np


class ContactCounter:
    """Counts contact events of one robot, one :meth:`update` per control period.

    Args:
        robot_geoms: The robot's MJCF geom elements (every one of them).
        floor_geom: The floor's MJCF geom element, whose contacts never count.

    Attributes:
        events: Contact events since the last :meth:`reset`.
    """

    def __init__(self, robot_geoms, floor_geom) -> None:
        self._robot_geoms = list(robot_geoms)
        self._floor_geom = floor_geom
        self.reset()

    def reset(self) -> None:
        """Forgets every contact: the next touch is a new event. Call at each episode start."""
        self.events = 0
        self._pairs: set[tuple[int, int]] = set()
        self._overlapping = False  # the body overlapped an obstacle's footprint last period
        self._is_robot_geom: np.ndarray | None = None  # looked up on the episode's physics

    def update(self, physics, clearance_m: float) -> int:
        """The contact events that began since the previous call.

        Args:
            physics: The episode's physics, after the period's physics steps.
            clearance_m: The body's distance to the nearest obstacle surface now (m), negative
                where it overlaps an obstacle's footprint.

        Returns:
            The number of new events (also added to :attr:`events`).
        """
        new = self._new_pairs(physics)
        overlapping = clearance_m < 0.0
        if overlapping and not self._overlapping and not self._pairs:
            new += 1  # an overlap the contact list missed (see the module docstring)
            self.events += 1
        self._overlapping = overlapping
        return new

    def _new_pairs(self, physics) -> int:
        """Counts contact pairs (robot geom, non-floor geom) that were not touching before."""
        if self._is_robot_geom is None:
            ids = [physics.bind(g).element_id for g in self._robot_geoms]
            self._is_robot_geom = np.zeros(physics.model.ngeom, dtype=bool)
            self._is_robot_geom[ids] = True
            self._floor_id = physics.bind(self._floor_geom).element_id
        ncon = physics.data.ncon
        if ncon == 0:
            self._pairs = set()
            return 0
        contact = physics.data.ptr.contact
        g1, g2 = contact.geom1[:ncon], contact.geom2[:ncon]
        robot1 = self._is_robot_geom[g1]
        robot2 = self._is_robot_geom[g2]
        other = np.where(robot1, g2, g1)
        mask = (robot1 ^ robot2) & (other != self._floor_id)
        pairs = {(int(a), int(b)) for a, b in zip(g1[mask], g2[mask], strict=True)}
        new = len(pairs - self._pairs)
        self._pairs = pairs
        self.events += new
        return new
