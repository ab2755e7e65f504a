"""A stage's device seconds before it moves, and the guards that refuse a stage too long.

The estimate is :mod:`selscan.device_time` on the head's timing as the stage's scan settings
leave it (speed and acceleration set by :meth:`~drivers.interface.ScannerDriver.set_scan`).
``[budget] device_seconds`` (``--max-device-seconds``) refuses a stage whose estimate exceeds
what is left of it; a coarse stage over :data:`~controller.config.LONG_COARSE_S` (4 device
hours) is refused unless confirmed (``--yes``): a mistyped step should cost a message, not a
night of head time.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

from controller.config import LONG_COARSE_S, SessionConfig, driver_mode_option, scan_settings
from controller.errors import DeviceTimeBudgetError
from drivers.interface import CONTINUOUS, STOP_AND_SHOOT, DeviceInfo, ScanSettings
from selscan.device_time import AxisTiming, HeadTiming, Pose, plan_time
from selscan.windows import ScanWindow


def timing_under(timing: HeadTiming, settings: ScanSettings) -> HeadTiming:
    """``timing`` with the speed and acceleration ``settings`` sets, rounded as the driver does."""

    def axis(a: AxisTiming) -> AxisTiming:
        speed, accel = a.speed_pos_s, a.accel_pos_s2
        if settings.speed_deg_s is not None:
            speed = round(settings.speed_deg_s / a.deg_per_pos)
        if settings.accel_deg_s2 is not None:
            accel = round(settings.accel_deg_s2 / a.deg_per_pos)
        top = None if a.top_speed_pos_s is None else max(a.top_speed_pos_s, speed)
        return dataclasses.replace(a, speed_pos_s=speed, accel_pos_s2=accel, top_speed_pos_s=top)

    return dataclasses.replace(timing, pan=axis(timing.pan), tilt=axis(timing.tilt))


@dataclass(frozen=True)
class StageEstimate:
    """What a stage will cost: rays, predicted device seconds (None: the head reports no
    timing), the settings it runs with, where the head ends, and what the operator should know
    of the figures (``detail``: a coarse stage in two passes is estimated at most first)."""

    stage: str
    rays: int
    seconds: float | None
    settings: ScanSettings
    end: Pose
    detail: str | None = None

    def describe(self) -> str:
        """One line for the operator."""
        mode = self.settings.mode.replace("_", "-")
        if self.settings.serpentine:
            mode += " serpentine"
        motion = ""
        if self.settings.speed_deg_s is not None:
            motion += f" at {self.settings.speed_deg_s:.4g} deg/s"
        if self.settings.accel_deg_s2 is not None:
            motion += f", {self.settings.accel_deg_s2:.4g} deg/s^2"
        cost = (
            "no estimate (the head reports no timing)"
            if self.seconds is None
            else f"estimated {format_seconds(self.seconds)} of device time"
        )
        detail = "" if self.detail is None else f" ({self.detail})"
        return f"{self.stage} stage: {self.rays:,} rays, {cost}, {mode}{motion}{detail}"

    def to_dict(self) -> dict[str, object]:
        """JSON form (``selscan run --dry-run --json``, the event log)."""
        return {
            "stage": self.stage,
            "rays": self.rays,
            "device_seconds_estimate": None if self.seconds is None else round(self.seconds, 3),
            **self.settings.to_dict(),
            **({} if self.detail is None else {"detail": self.detail}),
        }


def format_seconds(seconds: float) -> str:
    """``95.3 s``, ``12.5 min`` or ``45.1 h``."""
    if seconds < 120:
        return f"{seconds:.1f} s"
    if seconds < 7200:
        return f"{seconds / 60:.1f} min ({seconds:.0f} s)"
    return f"{seconds / 3600:.1f} h ({seconds:.0f} s)"


def estimate_stage(
    stage: str,
    windows: Sequence[ScanWindow],
    info: DeviceInfo,
    settings: ScanSettings,
    start: Pose = (0, 0),
    done_rows: Sequence[int] | None = None,
    *,
    detail: str | None = None,
) -> StageEstimate:
    """The device seconds of scanning ``windows`` in order from ``start`` with ``settings``.

    ``done_rows`` (per window, rows already stored by an interrupted run) leaves those out:
    a window's time is scaled to the rows it still lacks.
    """
    done = list(done_rows) if done_rows is not None else [0] * len(windows)
    rays = sum(
        w.n_points - d * (w.n_points // w.n_lines) for w, d in zip(windows, done, strict=True)
    )
    if info.timing is None or not windows:
        nothing = None if info.timing is None else 0.0
        return StageEstimate(stage, rays, nothing, settings, start, detail)
    plan = plan_time(windows, timing_under(info.timing, settings), settings.mode_bits, start)
    seconds = sum(
        w.seconds * (1 - d / w.window.n_lines) for w, d in zip(plan.windows, done, strict=True)
    )
    return StageEstimate(stage, rays, float(seconds), settings, plan.end, detail)


def check_stage(estimate: StageEstimate, config: SessionConfig, spent_s: float) -> None:
    """Refuse a stage whose estimate exceeds the budget left, or a coarse stage over 4 h.

    Raises
    ------
    DeviceTimeBudgetError
        With the estimate, the limit and what to change (exit code 2).
    """
    seconds = estimate.seconds
    if seconds is None:
        return
    budget = config.budget
    if budget.device_seconds is not None and seconds > budget.device_seconds - spent_s:
        left = max(0.0, budget.device_seconds - spent_s)
        raise DeviceTimeBudgetError(
            f"{estimate.describe()}: more than the {format_seconds(left)} left of the "
            f"device-time budget ({budget.device_seconds:g} s, --max-device-seconds / [budget] "
            "device_seconds): raise the budget, shrink the window or use a coarser step"
        )
    if estimate.stage == "coarse" and seconds > LONG_COARSE_S and not budget.confirm_long_coarse:
        raise DeviceTimeBudgetError(
            f"{estimate.describe()}: over the {LONG_COARSE_S / 3600:g}-hour guard; check "
            "the window and the coarse step (--pan, --tilt, --coarse-step), or run it anyway "
            "with --yes ([budget] confirm_long_coarse = true)"
        )


def session_scans(config: SessionConfig, info: DeviceInfo) -> dict[str, ScanSettings]:
    """The scan settings of the coarse and the fine stage on the identified head."""
    return {
        stage: scan_settings(config.scan.stage(stage), info, driver_mode_option(config))
        for stage in ("coarse", "fine")
    }


def legacy_scans(config: SessionConfig) -> dict[str, ScanSettings]:
    """What a session begun before ``[scan]`` ran with: the driver option ``mode``'s bits."""
    bits = driver_mode_option(config) or 0
    mode = CONTINUOUS if bits & 1 else STOP_AND_SHOOT
    return dict.fromkeys(("coarse", "fine"), ScanSettings(mode, bool(bits & 2)))
