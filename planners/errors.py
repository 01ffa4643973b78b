"""Typed errors raised by the off-line planner."""

from __future__ import annotations

__all__ = ["InvalidEndpointError", "NoPathError", "PlanningError"]


class PlanningError(ValueError):
    """Base class of every error the planner raises on purpose."""


class InvalidEndpointError(PlanningError):
    """The start or the goal is outside the arena or inside an inflated obstacle.

    The message names the point ("start" or "goal"), its coordinates (m, world frame) and the
    obstacle it is inside, or says "outside the arena" / "too close to the arena wall".
    """


class NoPathError(PlanningError):
    """No collision-free path was found; the message says which parameters to change."""
