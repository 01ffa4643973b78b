"""Property tests over random maps (hypothesis): any returned path is valid and not too short."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from planners.bspline import dense_samples
from planners.errors import NoPathError
from planners.roadmap import PlannerParams, plan
from planners.visibility import tangent_path
from planners.world import Box, Circle, WorldMap

SIZE = 3.0
MARGIN = PlannerParams().margin_m

coord = st.floats(0.0, SIZE, allow_nan=False)
inner = st.floats(MARGIN, SIZE - MARGIN, allow_nan=False)
box = st.builds(
    lambda x, y, w, h: Box(x, y, min(x + w, SIZE + 0.5), min(y + h, SIZE + 0.5)),
    coord, coord, st.floats(0.05, 1.2), st.floats(0.05, 1.2),
)  # fmt: skip
circle = st.builds(Circle, coord, coord, st.floats(0.05, 0.5))
obstacle_lists = st.lists(st.one_of(box, circle), min_size=2, max_size=10)
points = st.tuples(inner, inner)


@st.composite
def scenes(draw):
    """A random map, start and goal; obstacles covering the start or the goal are dropped."""
    start, goal = draw(points), draw(points)
    ends = np.array([start, goal])
    kept = tuple(
        ob for ob in draw(obstacle_lists)
        if WorldMap(SIZE, SIZE, (ob,)).obstacle_clearance(ends).min() >= MARGIN
    )  # fmt: skip
    return WorldMap(SIZE, SIZE, kept), start, goal


def _check(world, start, goal, params, seed):
    assume(np.hypot(goal[0] - start[0], goal[1] - start[1]) > 0.05)
    try:
        result = plan(world, start, goal, params, np.random.default_rng(seed))
    except NoPathError as err:
        # Either no path exists at all, or the roadmap's bound was reached (paper mode).
        try:
            tangent_path(world, start, goal, MARGIN)
        except NoPathError:
            return
        # A path exists: the message must say which parameter to change.
        assert "max_node_count" in str(err)
        FAILURES.append(str(err))
        return
    spline = result.spline()
    # The first and last control points are the start and goal exactly, but scipy evaluates the
    # clamped end's basis by de Boor's recursion, a product of knot-difference ratios that rounds
    # to 1 - 2^-53 for some knot spacings (201 control points: (1/t4) * t4 = 1 - 1.1e-16), so the
    # spline's end is the point to within an ulp or two, not bit for bit.
    np.testing.assert_allclose(spline(0.0), np.asarray(start), rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(spline(1.0), np.asarray(goal), rtol=0.0, atol=1e-12)
    np.testing.assert_array_equal(result.control_points[0], np.asarray(start))
    np.testing.assert_array_equal(result.control_points[-1], np.asarray(goal))
    _, pts = dense_samples(spline, 0.001)
    assert world.clearance(pts).min() >= MARGIN - 1e-9
    assert result.length_m >= result.optimal_length_m * (1.0 - 1e-9)


FAILURES: list[str] = []

SETTINGS = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
)


@SETTINGS
@given(scenes(), st.integers(0, 2**32 - 1))
def test_shortcut_paths_valid_and_no_shorter_than_optimum(scene, seed):
    world, start, goal = scene
    _check(world, start, goal, PlannerParams(max_node_count=144), seed)


@SETTINGS
@given(scenes(), st.integers(0, 2**32 - 1))
def test_paper_paths_valid_and_no_shorter_than_optimum(scene, seed):
    world, start, goal = scene
    _check(world, start, goal, PlannerParams(shortcut=False, max_node_count=144), seed)
