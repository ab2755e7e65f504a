"""The device-time model on hand-computed cases and its edge cases (docs/protocol.md 7)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from selscan.device_time import (
    AxisTiming,
    HeadTiming,
    ScanMode,
    lower_bound,
    plan_time,
    window_time,
)
from selscan.windows import ScanWindow

RES = 185.1428 / 3600  # degrees per position of the factory head
#: The factory head of docs/protocol.md section 2 with no base speed (its axes ramp from rest),
#: the case whose figures are easiest to compute by hand.
FACTORY = HeadTiming(AxisTiming(1000, 2000, RES, 2900), AxisTiming(1000, 2000, RES, 2900))
#: The same head at the top speed with its factory base speed, 1000 positions/s.
BASED = HeadTiming(AxisTiming(2900, 2000, RES, 2900, 1000), AxisTiming(2900, 2000, RES, 2900, 1000))
SS, CONT, SERP = 0, int(ScanMode.CONTINUOUS), int(ScanMode.CONTINUOUS | ScanMode.SERPENTINE)


def _window(p0: int, cols: int, dp: int, t0: int, rows: int, dt: int) -> ScanWindow:
    """A window given in positions."""
    return ScanWindow(
        p0 * RES, (p0 + (cols - 1) * dp) * RES, t0 * RES, (t0 + (rows - 1) * dt) * RES,
        dp * RES, dt * RES,
    )  # fmt: skip


def test_moves_are_trapezoids_or_triangles() -> None:
    axis = FACTORY.pan
    assert float(axis.move_s(0)) == 0.0
    # 1000 positions reach the top speed (ramps of 250 positions each): 1000/1000 + 1000/2000.
    assert float(axis.move_s(1000)) == pytest.approx(1.5)
    assert float(axis.move_s(-1000)) == pytest.approx(1.5)
    # 2 positions never reach it: 2 sqrt(2 / 2000).
    assert float(axis.move_s(2)) == pytest.approx(2 * math.sqrt(0.001))
    # Both profiles agree where they meet (v^2 / a = 500 positions).
    assert float(axis.move_s(500)) == pytest.approx(2 * math.sqrt(500 / 2000))


def test_moves_start_at_the_base_speed_and_ramp_above_it() -> None:
    axis = BASED.pan
    # 40 positions: a triangle from 1000 to sqrt(1000^2 + 2000 * 40), and back.
    assert float(axis.move_s(40)) == pytest.approx(2 * (math.sqrt(1000**2 + 80000) - 1000) / 2000)
    # The ramps from 1000 to 2900 cover (2900^2 - 1000^2) / 2000 = 3705 positions; past that
    # the move cruises, and what the ramps lose is (v - b)^2 / (a v).
    assert float(axis.move_s(5000)) == pytest.approx(5000 / 2900 + 1900**2 / (2000 * 2900))
    assert float(axis.move_s(3705)) == pytest.approx(2 * (2900 - 1000) / 2000)
    # At or below the base speed a move needs no ramp.
    slow = AxisTiming(800, 2000, RES, 2900, 1000)
    assert float(slow.move_s(400)) == pytest.approx(0.5)
    # A sweep capped at the shot rate ramps only from the base speed to that cap.
    assert float(axis.move_s(600, 2000)) == pytest.approx(
        2 * (math.sqrt(1000**2 + 2000 * 600) - 1000) / 2000
    )


@given(
    st.floats(0, 1e5),
    st.floats(1, 1e4),
    st.floats(1, 1e5),
    st.floats(0, 2e4),
)
def test_a_base_speed_never_slows_a_move_and_the_profiles_meet(
    d: float, v: float, a: float, b: float
) -> None:
    based = AxisTiming(v, a, RES, None, b)
    t = float(based.move_s(d))
    assert t <= float(AxisTiming(v, a, RES).move_s(d)) * (1 + 1e-12) + 1e-12
    assert t >= d / v * (1 - 1e-12)
    # The trapezoid and the triangle give the same time where they meet.
    edge = (v * v - min(b, v) ** 2) / a
    assert float(based.move_s(edge)) == pytest.approx(float(based.move_s(edge * (1 + 1e-9))))


def test_a_one_by_one_window_at_the_head_costs_one_shot() -> None:
    window = _window(100, 1, 1, -50, 1, 1)
    stop = window_time(window, FACTORY, SS, start=(100, -50))
    assert stop.approach_s == 0.0
    assert stop.turns_s == 0.0
    assert stop.seconds == pytest.approx(FACTORY.settle_s + FACTORY.measure_s)
    sweep = window_time(window, FACTORY, SERP, start=(100, -50))
    assert sweep.seconds == pytest.approx(FACTORY.measure_s)
    assert stop.rays == sweep.rays == 1
    assert stop.end == (100, -50)


def test_the_approach_is_the_slower_axis() -> None:
    window = _window(1000, 1, 1, 2, 1, 1)
    est = window_time(window, FACTORY, SS, start=(0, 0))
    assert est.approach_s == pytest.approx(1.5)  # pan 1000 positions; tilt 2 is faster


def test_a_stop_and_shoot_row_pays_a_step_settle_and_shot_per_point() -> None:
    est = window_time(_window(0, 3, 2, 0, 1, 1), FACTORY, SS)
    step = 2 * math.sqrt(2 / 2000)
    assert est.rows_s == pytest.approx(2 * step + 3 * (0.005 + 0.001))


def test_serpentine_turns_are_the_tilt_step_and_plain_rows_return() -> None:
    window = _window(0, 101, 1, 0, 4, 4)
    plain = window_time(window, FACTORY, CONT)
    serp = window_time(window, FACTORY, SERP)
    tilt_step = 2 * math.sqrt(4 / 2000)
    back = 2 * math.sqrt(100 / 2000)
    assert serp.turns_s == pytest.approx(3 * tilt_step)
    assert plain.turns_s == pytest.approx(3 * max(back, tilt_step))
    assert serp.end == (0, 12)
    assert plain.end == (100, 12)
    # Each row: a 100-position sweep, too short to reach cruise at 2000 positions/s^2.
    assert plain.rows_s == serp.rows_s == pytest.approx(4 * (2 * math.sqrt(100 / 2000) + 0.001))


def test_the_sweep_is_capped_by_the_rangefinder_rate() -> None:
    def head(speed: float) -> HeadTiming:
        axis = AxisTiming(speed, 100000, RES, 2900)
        return HeadTiming(axis, axis)

    ramp = 1 / 100000  # v / a per position/s of cruise: both ramps of a trapezoid together
    one_pos = _window(0, 201, 1, 0, 1, 1)
    # One position per shot: 1000 positions/s is already the 1 kHz shot rate, faster is no gain.
    at_shot_rate = 200 / 1000 + 1000 * ramp + 0.001
    assert window_time(one_pos, head(2900), CONT).rows_s == pytest.approx(at_shot_rate)
    assert window_time(one_pos, head(1000), CONT).rows_s == pytest.approx(at_shot_rate)
    assert window_time(one_pos, head(500), CONT).rows_s == pytest.approx(
        200 / 500 + 500 * ramp + 0.001
    )
    five_pos = _window(0, 201, 5, 0, 1, 1)
    assert window_time(five_pos, head(1000), CONT).rows_s == pytest.approx(
        1000 / 1000 + 1000 * ramp + 0.001
    )
    assert window_time(five_pos, head(2900), CONT).rows_s == pytest.approx(
        1000 / 2900 + 2900 * ramp + 0.001
    )


def test_a_short_sweep_is_ramp_bound() -> None:
    """At the factory 2000 positions/s^2 a 100-position sweep never reaches cruise."""
    row = _window(0, 101, 1, 0, 1, 1)
    assert window_time(row, FACTORY, CONT).rows_s == pytest.approx(
        2 * math.sqrt(100 / 2000) + 0.001
    )


def test_a_plan_chains_windows_from_where_the_last_one_ended() -> None:
    a = _window(-500, 11, 2, 0, 4, 2)
    b = _window(600, 11, 2, 100, 4, 2)
    plan = plan_time([a, b], FACTORY, SERP, start=(0, 0))
    first = window_time(a, FACTORY, SERP, (0, 0))
    second = window_time(b, FACTORY, SERP, first.end)
    assert plan.seconds == pytest.approx(first.seconds + second.seconds)
    assert plan.windows[1].approach_s == pytest.approx(float(FACTORY.move_s(1100, 94)))
    assert plan.rays == a.n_points + b.n_points
    assert plan.end == second.end
    assert plan_time([], FACTORY, SS, start=(3, 4)).seconds == 0.0


def test_the_lower_bound_counts_shots_and_travel_at_top_speed() -> None:
    window = _window(0, 291, 10, 0, 2, 1)  # rows of 2900 positions: 1 s each at top speed
    bound = lower_bound([window], FACTORY, SERP, start=(0, 0))
    assert bound.shots_s == pytest.approx(582 * 0.001)
    assert bound.travel_s == pytest.approx(2.0 + 1 / 2900)
    assert bound.seconds == bound.travel_s


@given(
    st.integers(-300, 300),
    st.integers(1, 60),
    st.integers(1, 12),
    st.integers(-200, 200),
    st.integers(1, 20),
    st.integers(1, 12),
    st.sampled_from([0, 1, 2, 3]),
)
def test_no_prediction_beats_its_lower_bound(
    p0: int, cols: int, dp: int, t0: int, rows: int, dt: int, mode: int
) -> None:
    window = _window(p0, cols, dp, t0, rows, dt)
    plan = plan_time([window, window], FACTORY, mode, start=(0, 0))
    assert plan.seconds >= plan.bound.seconds * (1 - 1e-9)
    assert plan.seconds > 0


def test_timing_from_the_heads_replies() -> None:
    replies = {"PR": 185.1428, "TR": 185.1428, "PS": 1000, "TS": 800, "PA": 2000, "TA": 3000}
    timing = HeadTiming.from_queries(replies | {"PU": 2900, "TU": 2900})
    assert timing.pan.deg_per_pos == pytest.approx(RES)
    assert (timing.tilt.speed_pos_s, timing.tilt.accel_pos_s2) == (800, 3000)
    assert timing.pan.top_speed == 2900
    assert HeadTiming.from_queries(replies).pan.top_speed == 1000
    assert HeadTiming.from_queries(replies).pan.base_speed_pos_s == 0  # none read: from rest
    based = HeadTiming.from_queries(replies | {"PB": 1000, "TB": 400})
    assert (based.pan.base_speed_pos_s, based.tilt.base_speed_pos_s) == (1000, 400)
    with pytest.raises(ValueError, match="needs the replies to PA"):
        HeadTiming.from_queries({k: v for k, v in replies.items() if k != "PA"})


def test_bad_input_is_refused_with_the_reason() -> None:
    window = _window(0, 3, 1, 0, 3, 1)
    with pytest.raises(ValueError, match=r"not one of 0\.\.3"):
        window_time(window, FACTORY, 4)
    with pytest.raises(ValueError, match="finer than the resolution"):
        window_time(ScanWindow.square((0, 1), (0, 1), 0.01), FACTORY, SS)
    with pytest.raises(ValueError, match="positive"):
        AxisTiming(0, 2000, RES)
    with pytest.raises(ValueError, match="top speed"):
        AxisTiming(1000, 2000, RES, 500)
    with pytest.raises(ValueError, match="base speed"):
        AxisTiming(1000, 2000, RES, None, -1)
    with pytest.raises(ValueError, match="measurement time"):
        HeadTiming(FACTORY.pan, FACTORY.tilt, measure_s=0)
