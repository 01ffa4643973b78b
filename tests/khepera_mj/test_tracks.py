"""Obstacle tracks: clustering, association, the velocity estimate and the lifecycle, on
synthetic hits (points on the side of a disc that faces the robot, with noise)."""

from __future__ import annotations

import numpy as np
import pytest

from khepera_mj.navigation.params import TrackParams
from khepera_mj.navigation.tracks import ObstacleTracker, TrackState, cluster_points

DT_S = 0.02
VELOCITY_TOLERANCE_MPS = 0.03  # the stated error of the velocity estimate after 1.5 s


def _hits(centre, radius, viewer, rng, count=3, noise_m=0.005):
    """Points on the arc of a disc that faces ``viewer`` (+-50 deg), with Gaussian noise."""
    towards = np.arctan2(viewer[1] - centre[1], viewer[0] - centre[0])
    angles = towards + rng.uniform(-np.radians(50), np.radians(50), count)
    points = np.column_stack((np.cos(angles), np.sin(angles))) * radius + centre
    return points + rng.normal(0.0, noise_m, points.shape)


def test_single_linkage_clusters():
    points = np.array([[0, 0], [0.1, 0], [0.2, 0], [1, 1], [1.05, 1.0], [3, 3]], dtype=float)
    clusters = cluster_points(points, 0.12)
    assert [c.tolist() for c in clusters] == [[0, 1, 2], [3, 4], [5]]
    assert cluster_points(np.zeros((0, 2)), 0.1) == []


def test_clusters_are_the_connected_components_of_the_link_graph():
    from scipy.sparse.csgraph import connected_components

    rng = np.random.default_rng(7)
    for _ in range(200):
        points = rng.uniform(0.0, 1.0, size=(int(rng.integers(1, 60)), 2))
        link = float(rng.uniform(0.01, 0.3))
        gaps = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
        _, labels = connected_components(gaps <= link, directed=False)
        _, first = np.unique(labels, return_index=True)
        expected = [np.flatnonzero(labels == labels[i]).tolist() for i in sorted(first)]
        assert [c.tolist() for c in cluster_points(points, link)] == expected


@pytest.mark.parametrize("velocity", [(0.2, 0.1), (-0.05, 0.0), (0.0, 0.3), (0.21, -0.21)])
def test_the_velocity_of_a_moving_disc_is_estimated_within_the_stated_error(velocity):
    rng = np.random.default_rng(1)
    tracker = ObstacleTracker(TrackParams())
    start, velocity = np.array([0.6, -0.2]), np.array(velocity)
    for k in range(int(1.5 / DT_S)):
        t = k * DT_S
        hits = _hits(start + velocity * t, 0.06, (0.0, 0.0), rng)
        tracks = tracker.update(hits, t, np.ones(len(hits), dtype=bool))  # seen coming in
    assert len(tracks) == 1
    (track,) = tracks
    assert track.state is TrackState.CONFIRMED
    assert np.hypot(*(track.velocity_mps - velocity)) < VELOCITY_TOLERANCE_MPS
    assert track.moving
    assert 0.02 < track.radius_m < 0.08


def test_a_static_obstacle_is_a_track_that_does_not_move():
    rng = np.random.default_rng(2)
    tracker = ObstacleTracker(TrackParams())
    for k in range(100):
        tracks = tracker.update(_hits((0.5, 0.3), 0.05, (0.0, 0.0), rng), k * DT_S)
    (track,) = tracks
    assert track.speed_mps < TrackParams().moving_mps
    assert not track.moving
    assert tracker.moving() == []


def test_two_crossing_obstacles_keep_their_tracks():
    """Two discs on parallel lanes 0.3 m apart, in opposite directions: each keeps its id."""
    rng = np.random.default_rng(3)
    tracker = ObstacleTracker(TrackParams())
    a0, b0 = np.array([0.2, 0.5]), np.array([1.0, 0.8])
    va, vb = np.array([0.2, 0.0]), np.array([-0.2, 0.0])
    ids_a, ids_b = set(), set()
    for k in range(int(3.0 / DT_S)):
        t = k * DT_S
        a, b = a0 + va * t, b0 + vb * t
        tracks = tracker.update(
            np.vstack((_hits(a, 0.05, (0.6, 0.0), rng), _hits(b, 0.05, (0.6, 0.0), rng))), t
        )
        if k > 10:
            assert len(tracks) == 2
            for track in tracks:
                (ids_a if np.hypot(*(track.position_m - a)) < 0.08 else ids_b).add(track.track_id)
    assert len(ids_a) == 1 and len(ids_b) == 1 and ids_a != ids_b
    by_id = {t.track_id: t for t in tracker.tracks}
    assert np.hypot(*(by_id[ids_a.pop()].velocity_mps - va)) < VELOCITY_TOLERANCE_MPS
    assert np.hypot(*(by_id[ids_b.pop()].velocity_mps - vb)) < VELOCITY_TOLERANCE_MPS


def test_lifecycle_tentative_confirmed_coasting_dead():
    p = TrackParams(confirm_hits=3, coast_s=0.5, tentative_coast_s=0.1)
    tracker = ObstacleTracker(p)
    point = np.array([[0.5, 0.5]])
    states = [tracker.update(point, k * DT_S)[0].state for k in range(3)]
    assert states == [TrackState.TENTATIVE, TrackState.TENTATIVE, TrackState.CONFIRMED]
    (track,) = tracker.update(np.zeros((0, 2)), 3 * DT_S)
    assert track.state is TrackState.COASTING
    assert tracker.update(np.zeros((0, 2)), 2 * DT_S + 0.49) != []
    assert tracker.update(np.zeros((0, 2)), 2 * DT_S + 0.51) == []  # dead after coast_s
    # A tentative track unseen for tentative_coast_s dies.
    tracker.update(point, 1.0)
    assert tracker.update(np.zeros((0, 2)), 1.0 + 0.11) == []


def test_a_coasting_track_is_predicted_on_and_picked_up_again():
    rng = np.random.default_rng(4)
    tracker = ObstacleTracker(TrackParams())
    v = np.array([0.15, 0.0])
    for k in range(50):
        tracker.update(_hits(np.array([0.3, 0.4]) + v * k * DT_S, 0.05, (0, 0), rng), k * DT_S)
    (before,) = tracker.tracks
    for k in range(50, 70):  # unseen for 0.4 s
        tracker.update(np.zeros((0, 2)), k * DT_S)
    (coasting,) = tracker.tracks
    assert coasting.state is TrackState.COASTING
    expected = before.position_m + before.velocity_mps * 20 * DT_S  # on the seen surface
    assert np.hypot(*(coasting.position_m - expected)) < 1e-9
    (after,) = tracker.update(_hits(np.array([0.3, 0.4]) + v * 70 * DT_S, 0.05, (0, 0), rng), 1.4)
    assert after.track_id == before.track_id and after.state is TrackState.CONFIRMED


def test_bad_params_name_the_field():
    with pytest.raises(ValueError, match=r"TrackParams\.cluster_m"):
        TrackParams(cluster_m=0.0)
    with pytest.raises(ValueError, match=r"TrackParams\.extent_gain"):
        TrackParams(extent_gain=1.5)


def test_a_fast_track_without_evidence_of_motion_is_not_moving():
    """The seen surface of a static obstacle slides as the robot's rays sweep along it: a
    velocity without a point in space seen free is not motion."""
    rng = np.random.default_rng(5)
    tracker = ObstacleTracker(TrackParams())
    v = np.array([0.2, 0.0])
    for k in range(50):
        (track,) = tracker.update(
            _hits(np.array([0.3, 0.4]) + v * k * DT_S, 0.05, (0, 0), rng), k * DT_S
        )
    assert track.speed_mps > 0.1 and not track.moving


def test_ray_history_finds_points_in_space_seen_free():
    from khepera_mj.navigation.tracks import RayHistory

    rays = RayHistory(window_s=0.6)
    # A ray from the origin along +x that reached 1 m at t = 0.
    rays.add(np.zeros((1, 2)), np.array([[1.0, 0.0]]), np.array([1.0]), 0.0)
    points = np.array([[0.5, 0.0], [0.5, 0.05], [0.99, 0.0], [-0.2, 0.0]])
    assert rays.intrusions(points, 0.05).tolist() == [False] * 4  # the ray is too recent
    assert rays.intrusions(points, 0.3).tolist() == [True, False, False, False]
    assert rays.intrusions(points, 0.7).tolist() == [False] * 4  # forgotten


def test_ray_history_over_many_periods_matches_testing_every_kept_ray():
    """The rows of expired rays are reused: the answer is still that of every ray of the
    last window_s at least min_age_s old, tested one by one (random rays and points)."""
    from khepera_mj.navigation.tracks import RayHistory

    rng = np.random.default_rng(7)
    history = RayHistory(window_s=0.3, min_age_s=0.1, across_m=0.05, short_m=0.03)
    kept: list[tuple[float, np.ndarray, np.ndarray, float]] = []
    for period in range(120):
        time_s = 0.02 * period
        points = rng.uniform(-1.0, 1.0, (int(rng.integers(0, 6)), 2))
        expected = np.zeros(len(points), dtype=bool)
        for t, origin, direction, reach in kept:
            if not (time_s - 0.3 <= t <= time_s - 0.1):
                continue
            rel = points - origin
            along = (rel * direction).sum(axis=1)
            across = np.abs(rel[:, 0] * direction[1] - rel[:, 1] * direction[0])
            expected |= (across < 0.05) & (along > 0.0) & (along < reach - 0.03)
        assert history.intrusions(points, time_s).tolist() == expected.tolist()
        k = int(rng.integers(0, 14))  # a varying number of rays a period
        angles = rng.uniform(-np.pi, np.pi, k)
        origins = rng.uniform(-0.5, 0.5, (k, 2))
        directions = np.column_stack((np.cos(angles), np.sin(angles)))
        reach = rng.uniform(0.1, 1.5, k)
        history.add(origins, directions, reach, time_s)
        kept += [(time_s, origins[i], directions[i], reach[i]) for i in range(k)]
