"""The emulated head's behaviour: axes, modes, clock, laser, rasters on a real mesh, faults."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from sim_helpers import ask, decode, drain_stream, end_of

from drivers.protocol import (
    RANGE_UNIT_M,
    EndStatus,
    EventFrame,
    ReplyFrame,
    SampleFrame,
    move_time_s,
)
from selscan.device_time import AxisTiming
from selscan.geometry import beam_directions
from sim_device.axis import move_seconds
from sim_device.device import DeviceConfig, EmulatedScanner
from sim_device.faults import FaultConfig, FaultInjector
from sim_device.rangefinder import NoiseModel, Rangefinder, RangefinderConfig
from sim_device.scene import Mesh, MeshScene

RES_DEG = 185.1428 / 3600.0
WALL_Z = 1.2


def wall_mesh(z: float = WALL_Z, half: float = 2.0) -> Mesh:
    """A square wall facing the scanner at distance ``z``."""
    vertices = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]])
    return Mesh(vertices, np.array([[0, 2, 1], [0, 3, 2]]), name="wall")


@pytest.fixture(scope="module")
def wall_laser() -> Rangefinder:
    config = RangefinderConfig(noise=NoiseModel(0.0, 0.0))
    return Rangefinder(MeshScene.from_mesh(wall_mesh()), config)


@pytest.fixture
def head(wall_laser: Rangefinder) -> EmulatedScanner:
    device = EmulatedScanner(wall_laser)
    device.take_boot_output()
    return device


def clock(device: EmulatedScanner) -> float:
    return float(ask(device, "$CK")[2:])


def test_power_up_state(head: EmulatedScanner) -> None:
    assert ask(head, "PP") == b"* 0\r\n"
    assert ask(head, "TP") == b"* 0\r\n"
    assert ask(head, "$LQ") == b"* 0\r\n"
    assert ask(head, "E") == b"* ED\r\n"
    assert ask(head, "F") == b"* FT\r\n"
    assert ask(head, "L") == b"* LE\r\n"
    assert ask(head, "$RQ") == b"* 0,IDLE,0,0\r\n"
    assert head.device_seconds == 0.0


def test_limits_reject_and_change_nothing(head: EmulatedScanner) -> None:
    assert ask(head, "TP700") == b"! E003 Maximum allowable tilt position is 604\r\n"
    assert ask(head, "TP-908") == b"! E003 Minimum allowable tilt position is -907\r\n"
    assert ask(head, "PP3000") == b"*\r\n"
    assert ask(head, "PO100").startswith(b"! E003")
    assert ask(head, "PP") == b"* 3000\r\n"


def test_limits_disabled_hit_the_hard_stop_with_an_event(head: EmulatedScanner) -> None:
    assert ask(head, "LD") == b"*\r\n"
    assert ask(head, "PP5000") == b"*\r\n!P\r\n"
    assert ask(head, "PP") == b"* 3200\r\n"
    assert ask(head, "TP-5000") == b"*\r\n!T\r\n"
    assert ask(head, "TP") == b"* -1000\r\n"


def test_move_time_follows_the_documented_profile(head: EmulatedScanner) -> None:
    ask(head, "PS2900")
    ask(head, "PP2000")
    ask(head, "TP-500")
    # Both axes move at once: the clock advances by the slower one. The pan ramps from its
    # base speed (1000) toward 2900; the tilt, at its factory 1000 = its base, needs no ramp.
    expected = max(move_time_s(2000, 2900, 2000, 1000), move_time_s(500, 1000, 2000, 1000))
    assert clock(head) == pytest.approx(expected, abs=1e-6)
    peak = math.sqrt(1000**2 + 2000 * 2000)  # a triangle from the base speed
    assert expected == pytest.approx(2 * (peak - 1000) / 2000)
    assert move_seconds(2000, 1000, 2000) == pytest.approx(2.5)
    assert move_seconds(100, 1000, 2000) == pytest.approx(2 * math.sqrt(100 / 2000))
    assert move_seconds(2000, 1000, 2000, base=1000) == pytest.approx(2.0)
    # Above the ramps' distance: cruise plus what the ramps lose, (v - b)^2 / (a v).
    assert move_seconds(5000, 2900, 2000, base=1000) == pytest.approx(
        5000 / 2900 + 1900**2 / (2000 * 2900)
    )


def test_the_base_speed_is_settable_and_times_moves(head: EmulatedScanner) -> None:
    assert ask(head, "PB") == b"* 1000\r\n"
    assert ask(head, "PB3000") == b"! E004 Allowable pan base speed is 0 to 2900\r\n"
    assert ask(head, "PB0") == b"*\r\n"
    ask(head, "PP1000")
    assert clock(head) == pytest.approx(1000 / 1000 + 1000 / 2000, abs=1e-6)  # from rest
    assert ask(head, "PU500") == b"*\r\n"
    assert ask(head, "TB") == b"* 1000\r\n"
    assert ask(head, "TU500") == b"*\r\n"
    assert ask(head, "TB") == b"* 500\r\n"  # never above the upper speed bound
    assert ask(head, "DF") == b"*\r\n"
    assert ask(head, "PB") == b"* 1000\r\n"


def test_speed_and_acceleration_change_the_timing(head: EmulatedScanner) -> None:
    assert ask(head, "PB0") == b"*\r\n"
    assert ask(head, "PS500") == b"*\r\n"
    assert ask(head, "PA1000") == b"*\r\n"
    ask(head, "PP1000")
    assert clock(head) == pytest.approx(1000 / 500 + 500 / 1000, abs=1e-6)
    assert ask(head, "PS3000") == b"! E004 Maximum allowable pan speed is 2900\r\n"
    assert ask(head, "PS5") == b"! E004 Minimum allowable pan speed is 10\r\n"
    assert ask(head, "PA0").startswith(b"! E005")


def test_speed_bounds_clamp_the_speed(head: EmulatedScanner) -> None:
    assert ask(head, "PU800") == b"*\r\n"
    assert ask(head, "PS") == b"* 800\r\n"
    assert ask(head, "PL900").startswith(b"! E004")
    assert ask(head, "PU20000").startswith(b"! E004")


def test_slaved_moves_wait_for_await(head: EmulatedScanner) -> None:
    ask(head, "S")
    ask(head, "PP1000")
    ask(head, "TP300")
    assert ask(head, "PP") == b"* 0\r\n"
    assert ask(head, "PO") == b"* 1000\r\n"
    assert ask(head, "A") == b"*\r\n"
    assert ask(head, "PP") == b"* 1000\r\n"
    assert ask(head, "TP") == b"* 300\r\n"
    assert clock(head) == pytest.approx(move_time_s(1000, 1000, 2000, 1000), abs=1e-6)


def test_offsets_add_to_the_target(head: EmulatedScanner) -> None:
    ask(head, "PP100")
    ask(head, "PO-250")
    assert ask(head, "PP") == b"* -150\r\n"


def test_halt_stops_a_scheduled_move(head: EmulatedScanner) -> None:
    ask(head, "PP3000")
    assert ask(head, "H") == b"*\r\n"
    assert ask(head, "PP") == b"* 0\r\n"


def test_reset_homes_and_switches_the_laser_off(head: EmulatedScanner) -> None:
    ask(head, "$LO")
    ask(head, "PP500")
    assert ask(head, "R") == b"!T!T!P!P*\r\n"
    assert ask(head, "PP") == b"* 0\r\n"
    assert ask(head, "$LQ") == b"* 0\r\n"
    assert clock(head) > 1.0


def test_echo_and_verbose_modes(head: EmulatedScanner) -> None:
    assert ask(head, "EE") == b"*\r\n"
    assert ask(head, "PP100") == b"PP100 *\r\n"
    ask(head, "ED")
    ask(head, "FV")
    assert ask(head, "PP") == b"* Current pan position is 100\r\n"


def test_settings_save_restore_factory(head: EmulatedScanner) -> None:
    ask(head, "PS700")
    ask(head, "DS")
    ask(head, "PS900")
    ask(head, "DR")
    assert ask(head, "PS") == b"* 700\r\n"
    ask(head, "DF")
    assert ask(head, "PS") == b"* 1000\r\n"


def test_baud_change_takes_effect_after_the_reply(head: EmulatedScanner) -> None:
    assert head.baud == 115200
    assert ask(head, "@(460800,0,F)") == b"*\r\n"
    assert head.baud == 460800
    assert ask(head, "@(1000,0,F)").startswith(b"! E007")
    assert head.baud == 460800


def test_single_measurement_hits_the_wall(head: EmulatedScanner) -> None:
    assert ask(head, "$LM") == b"! E104 Laser is off\r\n"
    ask(head, "$LO")
    ask(head, "PP194")
    reply = ask(head, "$LM")
    range_units, strength, flags = (int(x) for x in reply[2:].split(b","))
    pan = math.radians(194 * RES_DEG)
    assert range_units == round(WALL_Z / math.cos(pan) / RANGE_UNIT_M)
    assert flags & 1
    assert 0 < strength <= 255


def test_identify_and_version(head: EmulatedScanner) -> None:
    assert ask(head, "$ID") == b"* SELSCAN-H1,SH1-000001,1.0.0,1.0\r\n"
    assert ask(head, "V").startswith(b"* selscan head firmware 1.0.0")


def test_raster_points_lie_on_the_wall(head: EmulatedScanner) -> None:
    ask(head, "$LO")
    assert ask(head, "$RS-300,300,30,-200,200,50,2") == b"* 1,9,21\r\n"
    frames = decode(drain_stream(head))
    end = end_of(frames)
    assert (end.count, end.next_row, end.status) == (9 * 21, 9, EndStatus.COMPLETE)
    samples = [f for f in frames if isinstance(f, SampleFrame)]
    assert [f.seq for f in frames] == list(range(len(frames)))
    assert [f.row for f in samples] == list(range(9))
    for f in samples:
        pan_deg = f.pan_positions() * RES_DEG
        tilt_deg = np.full(f.count, f.tilt_pos * RES_DEG)
        points = beam_directions(pan_deg, tilt_deg) * (f.range_units * RANGE_UNIT_M)[:, None]
        # 0.1 mm quantisation of the range, nothing else: noise is off.
        assert np.allclose(points[:, 2], WALL_Z, atol=1e-4)
        assert (f.pan_step < 0) == (f.row % 2 == 1)
    assert ask(head, "$RQ") == b"* 1,COMPLETE,9,9\r\n"


def test_raster_clock_matches_the_timing_rules(head: EmulatedScanner) -> None:
    ask(head, "$LO")
    ask(head, "$RS0,100,10,0,0,1,0")
    drain_stream(head)
    step = move_time_s(10, 1000, 2000, 1000)  # at the base speed: no ramp
    assert step == pytest.approx(10 / 1000)
    assert clock(head) == pytest.approx(11 * (0.005 + 0.001) + 10 * step, abs=1e-6)


def test_continuous_raster_is_faster_than_stop_and_shoot(wall_laser: Rangefinder) -> None:
    times = []
    for mode in (0, 1):
        device = EmulatedScanner(wall_laser)
        ask(device, "$LO")
        ask(device, f"$RS0,200,2,0,0,1,{mode}")
        drain_stream(device)
        times.append(device.device_seconds)
    # 200 positions at the factory 1000 positions/s, which is the base speed: no ramp, then
    # the last shot.
    assert times[1] == pytest.approx(200 / 1000 + 0.001, abs=1e-6)
    assert times[1] < times[0] / 2


def test_continuous_sweep_pays_its_ramps(wall_laser: Rangefinder) -> None:
    """A sweep ramps from the base speed to its cruise: raising the acceleration shortens it,
    and so does the base speed; the cruise is capped by the rangefinder's 1 kHz (two
    positions per shot cap the sweep at 2000 positions/s)."""
    times = {}
    for accel, base in ((2000, 1000), (100000, 1000), (2000, 0)):
        device = EmulatedScanner(wall_laser)
        ask(device, "$LO")
        ask(device, f"PA{accel}")
        ask(device, f"PB{base}")
        ask(device, "PS2900")
        ask(device, "$RS0,600,2,0,0,1,1")
        drain_stream(device)
        times[accel, base] = device.device_seconds
    # 600 positions toward a cruise of 2000 positions/s: at 2000 positions/s^2 the ramps from
    # 1000 would need 1500 positions, so a triangle; at 100000 a trapezoid; from rest (PB0) a
    # triangle from 0. Each plus the last shot.
    peak = math.sqrt(1000**2 + 2000 * 600)
    assert times[2000, 1000] == pytest.approx(2 * (peak - 1000) / 2000 + 0.001, abs=1e-6)
    assert times[100000, 1000] == pytest.approx(
        600 / 2000 + 1000**2 / (100000 * 2000) + 0.001, abs=1e-6
    )
    assert times[2000, 0] == pytest.approx(2 * math.sqrt(600 / 2000) + 0.001, abs=1e-6)
    assert times[100000, 1000] < times[2000, 1000] < times[2000, 0]


def test_commands_during_a_stream(head: EmulatedScanner) -> None:
    ask(head, "$LO")
    ask(head, "$RS-100,100,10,-100,100,10,0")
    head.pump()
    busy = decode(head.receive(b"PP10 "))
    assert busy == [ReplyFrame(1, "! E102 Scan running")]
    halted = decode(head.receive(b"H "))
    assert isinstance(halted[0], ReplyFrame)
    assert halted[0].text == "*"
    assert end_of(halted).status == EndStatus.HALTED
    assert ask(head, "$RQ") == b"* 1,HALTED,1,21\r\n"


def test_resume_sends_the_same_rows(wall_laser: Rangefinder) -> None:
    whole = EmulatedScanner(wall_laser)
    ask(whole, "$LO")
    ask(whole, "$RS-100,100,20,-60,60,20,2")
    all_rows = [f for f in decode(drain_stream(whole)) if isinstance(f, SampleFrame)]
    resumed = EmulatedScanner(wall_laser)
    ask(resumed, "$LO")
    assert ask(resumed, "$RS-100,100,20,-60,60,20,2,4") == b"* 1,7,11\r\n"
    tail = [f for f in decode(drain_stream(resumed)) if isinstance(f, SampleFrame)]
    assert [f.row for f in tail] == [4, 5, 6]
    for a, b in zip(all_rows[4:], tail, strict=True):
        assert np.array_equal(a.range_units, b.range_units)
        assert (a.first_col, a.pan_step) == (b.first_col, b.pan_step)


def test_raster_beyond_a_hard_stop_ends_with_a_limit_event(head: EmulatedScanner) -> None:
    ask(head, "$LO")
    assert ask(head, "$RS3100,3300,50,0,10,10,0").startswith(b"! E003")
    ask(head, "LD")
    assert ask(head, "$RS3100,3300,50,0,10,10,0") == b"* 1,2,5\r\n"
    frames = decode(drain_stream(head))
    event = frames[0]
    assert isinstance(event, EventFrame)
    assert (event.code, event.axis) == (1, 1)
    assert end_of(frames).status == EndStatus.LIMIT


def test_raster_needs_the_laser_and_no_running_stream(head: EmulatedScanner) -> None:
    assert ask(head, "$RS0,10,1,0,0,1,0") == b"! E104 Laser is off\r\n"
    ask(head, "$LO")
    ask(head, "$RS0,10,1,0,0,1,0")
    again = decode(head.receive(b"$RS0,10,1,0,0,1,0 "))
    assert again == [ReplyFrame(0, "! E102 Scan running")]


def test_plain_ptu_does_not_know_the_extensions() -> None:
    ptu = EmulatedScanner(None, DeviceConfig(scan_extensions=False))
    banner = ptu.take_boot_output()[0]
    assert b"pan-tilt unit" in banner
    assert ask(ptu, "$ID").startswith(b"! E001")
    assert ask(ptu, "PP100") == b"*\r\n"


def test_injected_command_fault_then_recovery(wall_laser: Rangefinder) -> None:
    faults = FaultInjector(FaultConfig(fail_commands={"$LM": 2.0, "PP": math.inf}))
    device = EmulatedScanner(wall_laser, faults=faults)
    ask(device, "$LO")
    assert ask(device, "$LM").startswith(b"! E201")
    assert ask(device, "$LQ") == b"* 0\r\n", "a laser fault switches the laser off"
    ask(device, "$LO")
    assert ask(device, "$LM").startswith(b"! E201")
    ask(device, "$LO")
    assert ask(device, "$LM").startswith(b"* ")
    for _ in range(3):
        assert ask(device, "PP10").startswith(b"! E202")


def test_power_cycle_resets_the_head(wall_laser: Rangefinder) -> None:
    faults = FaultInjector(FaultConfig(power_cycle_after_s=1.0))
    device = EmulatedScanner(wall_laser, faults=faults)
    banner = device.take_boot_output()[0]
    ask(device, "$LO")
    ask(device, "PS1500")
    out = ask(device, "PP3000")
    assert out == b"*\r\n" + banner
    assert device.power_cycles == 1
    assert ask(device, "PS") == b"* 1000\r\n"
    assert ask(device, "$LQ") == b"* 0\r\n"
    assert ask(device, "PP") == b"* 0\r\n"
    assert device.device_seconds == 0.0


def test_power_cycle_cuts_a_stream_without_end(wall_laser: Rangefinder) -> None:
    device = EmulatedScanner(wall_laser, faults=FaultInjector(FaultConfig(power_cycle_after_s=0.5)))
    banner = device.take_boot_output()[0]
    ask(device, "$LO")
    ask(device, "$RS-300,300,10,-300,300,10,0")
    units = drain_stream(device)
    assert units[-1] == banner
    frames = decode(units[:-1])
    assert frames
    assert all(isinstance(f, SampleFrame) for f in frames)
    assert not device.streaming
    assert ask(device, "$RQ") == b"* 0,IDLE,0,0\r\n"


def test_homing_at_power_up_answers_busy(wall_laser: Rangefinder) -> None:
    now = [100.0]
    config = DeviceConfig(home_at_power_up=True)
    device = EmulatedScanner(wall_laser, config, wall_clock=lambda: now[0])
    assert device.homing
    assert ask(device, "PP") == b"! E101 Busy homing\r\n"
    now[0] += config.homing_s
    assert not device.homing
    assert ask(device, "PP") == b"* 0\r\n"
    assert clock(device) == pytest.approx(config.homing_s)


def test_injected_storage_fault_for_saving_commands(wall_laser: Rangefinder) -> None:
    faults = FaultInjector(FaultConfig(fail_commands={"DS": 1.0, "@": 2.0}))
    device = EmulatedScanner(wall_laser, faults=faults)
    assert ask(device, "DS").startswith(b"! E203")
    assert ask(device, "@(460800,0,T)").startswith(b"! E203")
    assert ask(device, "@(460800,0,F)").startswith(b"! E202")
    assert device.baud == 115200
    assert ask(device, "DS") == b"*\r\n"


@given(
    st.integers(-20000, 20000),
    st.integers(1, 10000),
    st.integers(1, 100000),
    st.integers(0, 10000),
)
def test_the_head_the_host_and_the_model_time_a_move_alike(d: int, v: int, a: int, b: int) -> None:
    """Three implementations on purpose (firmware, driver, planner): they must not drift."""
    device = move_seconds(d, v, a, base=b)
    assert move_time_s(d, v, a, b) == pytest.approx(device, rel=1e-12, abs=1e-12)
    model = AxisTiming(v, a, RES_DEG, None, b).move_s(d)
    assert float(model) == pytest.approx(device, rel=1e-12, abs=1e-12)
