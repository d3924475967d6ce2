"""The interaction distance shared by the drivers and the proximity cue, on constructed meetings."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim_server.cars.interaction import (
    CROSS,
    INF,
    SHARED,
    Meeting,
    closest_contact,
    contact,
    first_time_within,
    gap_closing_time,
)

CLEAR = 4.5


def test_crossing_distance_is_hypot_of_distances_to_the_point():
    meeting = Meeting(CROSS, 50.0, 30.0)
    c = contact(meeting, 44.0, 22.0, CLEAR)
    assert c.kind == CROSS
    assert c.distance == pytest.approx(10.0)  # 6-8-10
    assert (c.ahead_i, c.ahead_j) == (6.0, 8.0)


def test_crossing_stops_counting_once_either_car_cleared_it():
    meeting = Meeting(CROSS, 50.0, 30.0)
    assert contact(meeting, 50.0 + CLEAR + 0.1, 29.0, CLEAR) is None
    assert contact(meeting, 49.0, 30.0 + CLEAR + 0.1, CLEAR) is None
    assert contact(meeting, 50.0 + CLEAR - 0.1, 29.0, CLEAR) is not None


def test_shared_lane_gap_leader_and_follower():
    meeting = Meeting(SHARED, 40.0, 10.0, 80.0)  # [40, 80] on i is [10, 50] on j
    lead = contact(meeting, 45.0, 27.0, CLEAR)  # j at 27 -> 57 in i's coordinates
    assert lead.leader and lead.distance == pytest.approx(12.0)
    follow = contact(meeting, 60.0, 15.0, CLEAR)  # j at 15 -> 45, behind i
    assert follow.follower and follow.distance == pytest.approx(15.0)


def test_leader_counts_while_follower_still_approaches_the_merge():
    meeting = Meeting(SHARED, 40.0, 10.0, 80.0)
    c = contact(meeting, 35.0, 14.0, CLEAR)  # i not yet on the shared lane, j 4 m into it
    assert c.leader and c.distance == pytest.approx(9.0)


def test_merge_approach_is_a_crossing_at_the_merge_point():
    meeting = Meeting(SHARED, 40.0, 10.0, 80.0)
    c = contact(meeting, 34.0, 2.0, CLEAR)
    assert c.kind == CROSS and c.distance == pytest.approx(10.0)


def test_diverged_cars_no_longer_interact():
    meeting = Meeting(SHARED, 0.0, 0.0, 20.0)  # same inbound lane, then different turns
    assert contact(meeting, 30.0, 25.0, CLEAR) is None


def test_closest_contact_takes_the_nearest_link():
    meetings = (Meeting(CROSS, 50.0, 30.0), Meeting(CROSS, 20.0, 20.0))
    c = closest_contact(meetings, 15.0, 16.0, CLEAR)
    assert c.distance == pytest.approx(math.hypot(5, 4))


def test_first_time_within_matches_a_fine_time_scan():
    ai, aj, vi, vj, d, h = 30.0, 25.0, 8.0, 6.0, 10.0, 5.0
    t = first_time_within(ai, aj, vi, vj, d, h)
    scan = next(
        k * 1e-4 for k in range(50001) if math.hypot(ai - vi * k * 1e-4, aj - vj * k * 1e-4) < d
    )
    assert t == pytest.approx(scan, abs=2e-4)


def test_first_time_within_never_and_already():
    assert first_time_within(30.0, 0.0, 0.0, 0.0, 10.0, 5.0) == INF
    assert first_time_within(3.0, 4.0, 0.0, 0.0, 10.0, 5.0) == 0.0
    assert first_time_within(100.0, 100.0, 1.0, 1.0, 10.0, 5.0) == INF  # beyond the horizon


@given(st.floats(-50, 80), st.floats(-50, 80), st.floats(0, 12), st.floats(0, 12), st.floats(1, 20))
def test_first_time_within_is_a_true_first_entry(ai, aj, vi, vj, d):
    t = first_time_within(ai, aj, vi, vj, d, 5.0)
    if t != INF:
        assert math.hypot(ai - vi * t, aj - vj * t) <= d + 1e-6
        if t > 1e-6:
            tt = t * 0.999
            assert math.hypot(ai - vi * tt, aj - vj * tt) >= d - 1e-3


def test_gap_closing_time():
    assert gap_closing_time(20.0, 8.0, 6.0, 10.0, 10.0) == pytest.approx(5.0)
    assert gap_closing_time(20.0, 6.0, 8.0, 10.0, 10.0) == INF
    assert gap_closing_time(9.0, 6.0, 8.0, 10.0, 10.0) == 0.0
