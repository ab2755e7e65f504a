"""Scan time: device seconds of the dense raster and of the default selective session.

An operator pays for head time. For every built-in scene, and every mesh in ``../shared/meshes``
when that folder is present (placed as in ``selective_vs_uniform.py``), at 0.2 mm range noise,
in stop-and-shoot (``$RS`` mode 0) and continuous serpentine mode (``[driver] options =
{ mode = 3 }``), this measures on the in-process emulator through the serial driver:

- the dense raster of the object's window at the fine step;
- the default selective session (``refine_edges``, one level, the coarse raster included), as
  ``selective_vs_uniform.py`` runs it (a test holds that to ``selscan run``'s merged model);

each with its device seconds (the head's ``$CK``), the device-time model's prediction
(:mod:`selscan.device_time`, fed what the head reports), its feature completeness at
tau = 0.25 % D, and the lower bound: the rays at the rangefinder's rate and the path of its rows
at the axes' top speed (``PU``/``TU``). It writes the tables to ``docs/results.md``, section
``## Scan time``.

Run ``python benchmarks/scan_time.py`` (minutes), ``--quick`` for one scene with a coarser
ground truth (no file written unless ``--write``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import selective_vs_uniform as svu
from _results_doc import replace_section

from controller.artifacts import limits_of
from controller.config import validate_config
from controller.session import start_session
from controller.session_keys import PlanKey
from controller.stage_time import session_scans, timing_under
from controller.store import SessionStore
from drivers.protocol import Command
from drivers.registry import create_driver
from selscan.device_time import TIMING_QUERIES, HeadTiming, lower_bound, plan_time
from selscan.evaluation import GroundTruth
from selscan.fine_sweeps import plan_sweeps
from selscan.merge import merge_clouds
from selscan.planning import GridOrigin
from selscan.scan_cloud import ScanCloud
from selscan.selection import make_strategy
from selscan.strategies.base import SelectionRequest
from selscan.sweep_plan import FineGrid
from selscan.sweep_shapes import shape_times
from selscan.windows import ScanWindow
from sim_device.scene import Mesh
from sim_device.urlhandler import register_url_handler

SECTION = "## Scan time"
NOISE = svu.NOISE_LEVELS["tau"]
STRATEGY = "refine_edges"  # the default rule of `selscan run`, one level
MODES = {"stop-and-shoot": 0, "continuous": 3}
#: Heads of the time-aware comparison (continuous serpentine): speed and base speed in
#: positions/s, acceleration in positions/s^2, set on both axes (``PS``/``TS``, ``PA``/``TA``,
#: ``PB``/``TB``) at connect. The first is a session's default on the factory head.
HEADS = {
    "session: PS 2900, PA 2000": (2900, 2000, 1000),
    "PA 20000": (2900, 20000, 1000),
    "PA 100000": (2900, 100000, 1000),
    "no base speed: PB 0, PA 2000": (2900, 2000, 0),
}
#: The time-aware planner with row windows only, and with column windows too.
PLANNERS = {"rows": False, "rows + columns": True}


class TimedScanner(svu.Scanner):
    """The benchmark's scanner in a raster mode, logging every raster and its device seconds."""

    def __init__(self, url: str, mode: int, head: tuple[int, int, int] | None = None) -> None:
        self.log: list[tuple[ScanWindow, float]] = []
        self.driver = create_driver("serial", url, {"mode": mode})
        self.info = self.driver.open()
        self.limits = limits_of(self.info)
        if head is not None:  # the head's own commands, as an operator's tool would send them
            link = self.driver._require_link()  # type: ignore[attr-defined]
            speed, accel, base = head
            for op, value in zip(
                ("PS", "TS", "PA", "TA", "PB", "TB"),
                (speed, speed, accel, accel, base, base),
                strict=True,
            ):
                link.exchange(Command(op, value))
            queried = {op: link.query_float(op) for op in TIMING_QUERIES}
            self.timing: HeadTiming = HeadTiming.from_queries(queried)
        elif self.info.timing is None:
            raise RuntimeError(f"{self.info.model} reports no timing to predict device time")
        else:
            self.timing = self.info.timing
        self.head_timing, self.mode_bits, self.pose = self.timing, mode, (0, 0)
        self.settings = svu.session_settings(self.info, mode)  # once as_a_session applies it

    def as_a_session(self) -> None:
        """Run the rasters as a session with no ``[scan]`` table does in this mode: the top
        speed, the head's own acceleration (the timing follows)."""
        settings = svu.session_settings(self.info, self.mode_bits)
        self.settings = settings
        self.driver.set_scan(settings)
        self.timing = self.head_timing = timing_under(self.timing, settings)

    def raster(self, window: ScanWindow) -> tuple[ScanCloud, float]:
        """The base's raster, logged."""
        cloud, seconds = super().raster(window)
        self.log.append((window, seconds))
        return cloud, seconds


@dataclass(frozen=True)
class Measured:
    """One acquisition in one mode: what it cost, what the model said, what it gave."""

    object: str
    mode: str
    cloud: str
    rays: int
    seconds: float
    predicted: float
    coarse_s: float  # the coarse stage's device seconds, both passes (selective only, else 0)
    moves_s: float  # the model's share of moves: to each window, and between its rows
    worst_raster: float  # the largest |predicted / measured - 1| of any single raster
    shots_s: float
    travel_s: float
    feature_completeness: float

    @property
    def bound(self) -> float:
        """The lower bound: the larger of shots and travel."""
        return max(self.shots_s, self.travel_s)


def measure(
    name: str, mesh: Mesh, source: str, truth: GroundTruth, mode: str, setup: svu.Setup
) -> tuple[Measured, Measured]:
    """The dense raster and the default selective session of one object in one mode."""
    window = svu.coarse_window(mesh, setup.coarse_step)
    results: list[Measured] = []
    for cloud in ("dense", "selective"):
        scanner = TimedScanner(f"scansim://?{source}&seed={setup.seed}&noise={NOISE}", MODES[mode])
        scanner.as_a_session()
        try:
            if cloud == "dense":
                acquired = svu.uniform(scanner, window, setup.fine_pos, setup.fine_pos)
            else:
                shot = svu.coarse_scan(scanner, window, setup)
                coarse_s = shot.seconds  # both passes
                model = svu.train_maps(shot.cloud, setup.seed)["GNG"]
                acquired = svu.selective(scanner, shot, model, STRATEGY, setup, {})
        finally:
            scanner.close()
        windows = [w for w, _ in scanner.log]
        plan = plan_time(windows, scanner.timing, MODES[mode])
        worst = max(
            abs(est.seconds / seconds - 1)
            for est, (_, seconds) in zip(plan.windows, scanner.log, strict=True)
        )
        bound = lower_bound(windows, scanner.timing, MODES[mode])
        row = svu.score(cloud, acquired, truth)
        results.append(
            Measured(
                name,
                mode,
                cloud,
                acquired.rays,
                acquired.seconds,
                plan.seconds,
                coarse_s if cloud == "selective" else 0.0,
                sum(w.approach_s + w.turns_s for w in plan.windows),
                worst,
                bound.shots_s,
                bound.travel_s,
                row.feature_completeness,
            )
        )
    return results[0], results[1]


@dataclass(frozen=True)
class HeadRow:
    """One object on one head (continuous serpentine): dense, today's plan, the time-aware one."""

    object: str
    head: str
    planner: str  # "rows", or "rows + columns" (a head with $RS mode value 4)
    dense_s: float
    today_s: float
    timed_s: float
    timed_model_s: float
    shape: str
    extra_poses: int
    rays: tuple[int, int, int]  # dense, today, time-aware
    completeness: tuple[float, float, float]
    bound_s: float  # the time-aware session's lower bound
    coarse_s: float
    floor_s: float  # coarse, plus each wanted pose at the fine sweep's speed: no plan does better
    columns_s: float | None = None  # the model's shapes (coarse included), with --shapes
    column_share: float = 0.0  # of the time-aware plan's rays, swept by columns
    model_column_share: float = 0.0  # of the poses, in the model's columns plan (--shapes)
    segmented_s: float | None = None
    segmented_bound_s: float | None = None


def _fine(
    scanner: TimedScanner, coarse: ScanCloud, coarse_s: float, windows: Sequence[ScanWindow]
) -> svu.Acquired:
    """Scan one fine level's windows and merge them with the coarse cloud (as ``selective``)."""
    parts = [coarse.at_level(0, -1, ())]
    seconds = coarse_s
    for w in windows:
        cloud, s = scanner.raster(w)
        parts.append(cloud.at_level(1, 0, (w,)))
        seconds += s
    merged = merge_clouds(parts, "replace")
    rays = coarse.pan_deg.size + sum(w.n_points for w in windows)
    return svu.Acquired(merged.points, rays, seconds)


def measure_heads(
    name: str, mesh: Mesh, source: str, truth: GroundTruth, setup: svu.Setup, shapes: bool
) -> list[HeadRow]:
    """Dense, today's default session and the time-aware plan of it, on every head of HEADS.

    The regions are chosen once, on the first head's coarse scan (a continuous row's shots are
    taken at the nominal grid positions whatever the head's speed, so the coarse cloud, and
    the regions, do not depend on it).
    """
    window = svu.coarse_window(mesh, setup.coarse_step)
    url = f"scansim://?{source}&seed={setup.seed}&noise={NOISE}"
    mode = MODES["continuous"]
    windows: tuple[ScanWindow, ...] | None = None
    out: list[HeadRow] = []
    for head, settings in HEADS.items():
        dense_scanner = TimedScanner(url, mode, settings)
        try:
            dense = svu.uniform(dense_scanner, window, setup.fine_pos, setup.fine_pos)
        finally:
            dense_scanner.close()
        scanner = TimedScanner(url, mode, settings)
        try:
            coarse, coarse_s = scanner.raster(window)
            origin = GridOrigin(float(coarse.pan_deg.min()), float(coarse.tilt_deg.min()))
            if windows is None:
                model = svu.train_maps(coarse, setup.seed)["GNG"]
                request = SelectionRequest(origin, scanner.limits, setup.fine_step, setup.margin, 4)
                plan = make_strategy(STRATEGY, {}).select(coarse, model, request).plan
                windows = tuple(w.window for w in plan.windows)
            today = _fine(scanner, coarse, coarse_s, windows)
        finally:
            scanner.close()
        for planner, columns in PLANNERS.items():
            out.append(
                _timed_row(
                    (name, head, planner),
                    url,
                    settings,
                    window,
                    windows,
                    origin,
                    setup,
                    (dense, today),
                    truth,
                    shapes and not columns,
                    columns,
                )
            )
    return out


def _timed_row(
    label: tuple[str, str, str],
    url: str,
    settings: tuple[int, int, int],
    window: ScanWindow,
    windows: tuple[ScanWindow, ...],
    origin: GridOrigin,
    setup: svu.Setup,
    dense_today: tuple[svu.Acquired, svu.Acquired],
    truth: GroundTruth,
    shapes: bool,
    columns: bool,
) -> HeadRow:
    """The time-aware plan of ``windows`` scanned from the coarse raster's end, as a session."""
    mode = MODES["continuous"]
    dense, today = dense_today
    scanner = TimedScanner(url, mode, settings)
    try:
        coarse, coarse_s = scanner.raster(window)
        timing = scanner.timing
        grid = FineGrid(origin.pan_deg, origin.tilt_deg, setup.fine_step, setup.fine_step)
        start = plan_time([window], timing, mode).end
        timed_plan = plan_sweeps(windows, grid, timing, mode, start, columns=columns)
        timed = _fine(scanner, coarse, coarse_s, timed_plan.windows)
    finally:
        scanner.close()
    fc = [
        svu.score(k, a, truth).feature_completeness
        for k, a in (("dense", dense), ("today", today), ("timed", timed))
    ]
    bound = lower_bound([window, *timed_plan.windows], timing, mode)
    dp = timing.pan.step_pos(setup.fine_step)
    wanted = grid.cells(windows).shape[0]
    floor = coarse_s + wanted * dp / min(timing.pan.speed_pos_s, dp / timing.measure_s)
    extra: dict[str, float | None] = {}
    share = sum(w.n_points for w in timed_plan.windows if w.by_columns) / max(
        timed_plan.n_points, 1
    )
    if shapes:
        st = shape_times(grid.cells(windows), grid, timing, mode, start)
        extra = {
            "columns_s": coarse_s + st.columns_s,
            "segmented_s": coarse_s + st.segmented_s,
            "segmented_bound_s": coarse_s + st.segmented_bound_s,
            "model_column_share": st.column_share,
        }
    name, head, planner = label
    print(
        f"#   {name} {head} {planner}: dense {dense.seconds:.0f} s, today {today.seconds:.0f} s, "
        f"time-aware {timed.seconds:.0f} s ({timed_plan.shape})",
        file=sys.stderr,
        flush=True,
    )
    return HeadRow(
        name,
        head,
        planner,
        dense.seconds,
        today.seconds,
        timed.seconds,
        coarse_s + timed_plan.seconds,
        timed_plan.shape,
        timed_plan.extra_poses,
        (dense.rays, today.rays, timed.rays),
        (fc[0], fc[1], fc[2]),
        bound.seconds,
        coarse_s,
        floor,
        column_share=share,
        **extra,
    )


def _share(r: HeadRow) -> str:
    return f", {100 * r.column_share:.0f} % of rays by columns" if r.column_share else ""


def head_table(rows: Sequence[HeadRow]) -> list[str]:
    """Per object and head: device seconds over dense of today's plan and the time-aware one."""

    def pct(x: float | None, dense: float) -> str:
        return "" if x is None else f"{100 * x / dense:.0f} %"

    shapes = any(r.columns_s is not None for r in rows)
    head = (
        "| object | head | planner | dense s | coarse / dense | rule's windows / dense | "
        "time-aware / dense "
        "| time-aware: model / device | shape, extra poses | feature compl. dense, rule's, "
        "time-aware % | time-aware / bound | floor / dense |"
    )
    rule = "|---|---|---|---:|---:|---:|---:|---:|---|---|---:|---:|"
    if shapes:
        head += " columns (model) / dense | segmented rows (model) / dense, bound |"
        rule += "---:|---:|"
    lines = [head, rule]
    for r in rows:
        line = (
            f"| {r.object} | {r.head} | {r.planner} | {r.dense_s:.1f} | "
            f"{pct(r.coarse_s, r.dense_s)} | "
            f"{pct(r.today_s, r.dense_s)} | **{pct(r.timed_s, r.dense_s)}** | "
            f"{r.timed_model_s / r.timed_s:.4f} | {r.shape}, {r.extra_poses:,}"
            f"{_share(r)} | "
            f"{r.completeness[0]:.1f}, {r.completeness[1]:.1f}, {r.completeness[2]:.1f} | "
            f"{r.timed_s / r.bound_s:.1f} | {pct(r.floor_s, r.dense_s)} |"
        )
        if shapes and r.columns_s is not None:
            line += (
                f" {pct(r.columns_s, r.dense_s)} ({100 * r.model_column_share:.0f} % of poses "
                f"as columns) | {pct(r.segmented_s, r.dense_s)}, "
                f"{pct(r.segmented_bound_s, r.dense_s)} |"
            )
        elif shapes:
            line += " | |"
        lines.append(line)
    return lines


#: The door session of issue 11, as a new user runs it (``selscan run --pan=-22:24 --tilt=-22:22
#: --coarse-step 1 --fine-step 0.25``, the emulator's default noise, every other setting default).
ISSUE_PAN, ISSUE_TILT, ISSUE_COARSE, ISSUE_FINE = (-22.0, 24.0), (-22.0, 22.0), 1.0, 0.25


def stored_windows(root: Path) -> tuple[list[ScanWindow], list[ScanWindow]]:
    """A finished one-level session's coarse rasters in scan order (as shot: its rows at the
    fine pan step where that was free, in one pass or two) and its fine windows in scan order
    (the level-1 plan), read through the store."""
    store = SessionStore.open(root)
    coarse = [store.read_window(k) for k in store.coarse_rasters()]
    plan = store.read_plan(PlanKey(1))
    if plan is None:
        raise RuntimeError(f"{root}: the session stored no level-1 plan")
    return coarse, [roi.windows[i] for roi, i in plan.windows_in_scan_order()]


def issue_session(mode: str) -> tuple[float, float, float, float]:
    """The issue's door session through ``start_session`` (what ``selscan run`` calls).

    Returns its device seconds and the model's, then the dense raster's at the fine step (the
    ``selscan raster`` window) and the model's; the session's rasters are read back from its
    manifest (the snapped coarse window) and its plan (the fine windows in scan order).
    """
    url = "scansim://?scene=door"
    with tempfile.TemporaryDirectory(prefix="selscan-scan-time-") as tmp:
        config = validate_config(
            {
                "driver": {"url": url, "options": {"mode": MODES[mode]}},
                "coarse": {"pan_deg": ISSUE_PAN, "tilt_deg": ISSUE_TILT, "step_deg": ISSUE_COARSE},
                "fine": {"step_deg": ISSUE_FINE},
                "output": {"dir": str(Path(tmp) / "s")},
            }
        )
        outcome = start_session(config)
        if outcome.state != "done":
            raise RuntimeError(f"the issue's door session ended {outcome.state}: {outcome.error}")
        coarse, fine = stored_windows(Path(tmp) / "s")
    scanner = TimedScanner(url, MODES[mode])
    try:  # the dense raster with the session's scan settings (the top speed, its mode)
        settings = session_scans(config, scanner.info)["fine"]
        scanner.driver.set_scan(settings)
        timing = timing_under(scanner.timing, settings)
        dense = ScanWindow.square(ISSUE_PAN, ISSUE_TILT, ISSUE_FINE)
        _, dense_s = scanner.raster(dense)
    finally:
        scanner.close()
    model = plan_time([*coarse, *fine], timing, MODES[mode]).seconds
    session_s = float(outcome.result["device_seconds"])
    return session_s, model, dense_s, plan_time([dense], timing, MODES[mode]).seconds


def issue_table() -> list[str]:
    """The issue's door figures, measured again: session and dense raster, both modes."""
    lines = [
        "| mode | selective session: device s (model s) | dense raster at 0.25 deg: device s "
        "(model s) | selective / dense |",
        "|---|---:|---:|---:|",
    ]
    for mode in MODES:
        sel, sel_model, dense, dense_model = issue_session(mode)
        lines.append(
            f"| {mode} | {sel:.1f} ({sel_model:.1f}) | {dense:.1f} ({dense_model:.1f}) | "
            f"{100 * sel / dense:.0f} % |"
        )
    return lines


def table(rows: Sequence[Measured]) -> list[str]:
    """Every acquisition: measured and predicted seconds, completeness, bounds."""
    lines = [
        "| object | mode | cloud | rays | device s | of which coarse | model s | model / device "
        "| worst raster | moves (model) | feature compl. % | bound: shots s | bound: travel s | "
        "device / bound |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r.object} | {r.mode} | {r.cloud} | {r.rays:,} | {r.seconds:.1f} | "
            f"{r.coarse_s:.1f} | {r.predicted:.1f} | {r.predicted / r.seconds:.4f} | "
            f"{100 * r.worst_raster:.2f} % | {100 * r.moves_s / r.seconds:.0f} % | "
            f"{r.feature_completeness:.1f} | {r.shots_s:.1f} | {r.travel_s:.1f} | "
            f"{r.seconds / r.bound:.1f} |"
        )
    return lines


def summary(pairs: Sequence[tuple[Measured, Measured]]) -> list[str]:
    """Per object: the selective session's share of the dense raster's seconds, each mode."""
    by_object: dict[str, dict[str, tuple[Measured, Measured]]] = {}
    for dense, sel in pairs:
        by_object.setdefault(dense.object, {})[dense.mode] = (dense, sel)
    lines = [
        "| object | stop-and-shoot: selective / dense s | continuous: selective / dense s | "
        "selective share of dense, stop-and-shoot | continuous | continuous selective vs "
        "stop-and-shoot selective | feature compl. dense, selective % |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, modes in by_object.items():
        ss_d, ss_s = modes["stop-and-shoot"]
        c_d, c_s = modes["continuous"]
        lines.append(
            f"| {name} | {ss_s.seconds:.0f} / {ss_d.seconds:.0f} | {c_s.seconds:.0f} / "
            f"{c_d.seconds:.0f} | {100 * ss_s.seconds / ss_d.seconds:.0f} % | "
            f"**{100 * c_s.seconds / c_d.seconds:.0f} %** | "
            f"{ss_s.seconds / c_s.seconds:.1f}x faster | "
            f"{c_d.feature_completeness:.1f}, {c_s.feature_completeness:.1f} |"
        )
    return lines


def headline(pairs: Sequence[tuple[Measured, Measured]]) -> str:
    """The figures that answer the question, computed from the rows."""

    def span(values: Sequence[float], unit: str = " %") -> str:
        if not values:
            return "n/a"
        lo, hi = f"{min(values):.0f}", f"{max(values):.0f}"
        return f"{lo}{unit}" if lo == hi else f"{lo}-{hi}{unit}"

    def share(mode: str) -> list[float]:
        return [100 * s.seconds / d.seconds for d, s in pairs if d.mode == mode]

    cont = [(d, s) for d, s in pairs if d.mode == "continuous"]
    stop = {d.object: s for d, s in pairs if d.mode == "stop-and-shoot"}
    speedup = [stop[s.object].seconds / s.seconds for _, s in cont if s.object in stop]
    losing = [s.object for d, s in cont if s.seconds > d.seconds]
    gap = [d.feature_completeness - s.feature_completeness for d, s in cont]
    over_bound = [s.seconds / s.bound for _, s in cont]
    moves_sel = [100 * s.moves_s / s.seconds for _, s in cont]
    moves_dense = [100 * d.moves_s / d.seconds for d, _ in cont]
    worst = max((max(d.worst_raster, s.worst_raster) for d, s in pairs), default=0.0)
    return (
        f"**What it says.** The default selective session costs {span(share('stop-and-shoot'))} "
        f"of the dense raster's device seconds in stop-and-shoot, but {span(share('continuous'))} "
        f"in continuous serpentine mode, where it is slower than the dense raster on "
        f"{len(losing)} of {len(cont)} objects"
        + (f" ({', '.join(losing)})" if losing else "")
        + f". Why: in continuous mode the session spends {span(moves_sel)} of its seconds "
        f"moving to its windows and between their rows (the dense raster {span(moves_dense)}), "
        "because its fine windows are many short sweeps. Continuous mode makes the selective "
        "session "
        f"{span(speedup, 'x')} faster than in stop-and-shoot. In continuous mode the session "
        f"takes {span(over_bound, 'x')} its lower bound and lies {span(gap, ' points')} of "
        "feature completeness below the dense raster. The device-time model predicted every "
        f"raster of every row within {100 * worst:.2g} % of the head's clock."
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one scene, smaller ground truth")
    parser.add_argument("--objects", default="", help="comma-separated scene/mesh names")
    parser.add_argument(
        "--meshes",
        type=Path,
        default=svu.MESH_DIR,
        help=f"folder of shared meshes, skipped when missing (default {svu.MESH_DIR})",
    )
    parser.add_argument(
        "--shapes",
        action="store_true",
        help="also price columns and segmented rows with the model (sweep_shapes; slower)",
    )
    parser.add_argument("--write", action="store_true", help="write docs/results.md")
    parser.add_argument("--no-write", action="store_true", help="do not write docs/results.md")
    args = parser.parse_args(argv)
    setup = svu.Setup(max_samples=200_000 if args.quick else svu.Setup().max_samples)
    register_url_handler()
    default_meshes, svu.MESH_DIR = svu.MESH_DIR, args.meshes  # where svu.objects looks
    started = time.perf_counter()
    pairs: list[tuple[Measured, Measured]] = []
    by_head: list[HeadRow] = []
    only = [o for o in args.objects.split(",") if o]
    for name, mesh, source in svu.objects(args.quick, only):
        t0 = time.perf_counter()
        truth = GroundTruth(mesh.vertices, mesh.triangles, seed=0, max_samples=setup.max_samples)
        for mode in MODES:
            pairs.append(measure(name, mesh, source, truth, mode, setup))
        by_head += measure_heads(name, mesh, source, truth, setup, args.shapes)
        print(f"# {name}: {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    issue = [] if args.quick else issue_table()
    rows = [r for pair in pairs for r in pair]
    command = "python benchmarks/scan_time.py" + (" --quick" if args.quick else "")
    if args.objects:
        command += f" --objects {args.objects}"
    if args.shapes:
        command += " --shapes"
    if args.meshes != default_meshes:
        command += f" --meshes {args.meshes}"
    body = "\n".join(
        [
            intro(setup, command, time.perf_counter() - started, rows),
            "",
            headline(pairs),
            "",
            *summary(pairs),
            "",
            "Every acquisition:",
            "",
            *table(rows),
            "",
            "### The time-aware fine plan (issue 11 section 2)",
            "",
            heads_intro(by_head),
            "",
            *head_table(by_head),
            *(
                [
                    "",
                    "The door session of issue 11 (`selscan run --pan=-22:24 --tilt=-22:22 "
                    "--coarse-step 1 --fine-step 0.25`, the emulator's default noise), run again "
                    "through the session code, beside `selscan raster` of the same window at "
                    "0.25 deg:",
                    "",
                    *issue,
                ]
                if issue
                else []
            ),
        ]
    )
    print(body, flush=True)
    if (args.write or not args.quick) and not args.no_write:
        replace_section(svu.RESULTS, SECTION, body)
        print(f"wrote {svu.RESULTS}", file=sys.stderr)
    return 0


def heads_intro(rows: Sequence[HeadRow]) -> str:
    """What the time-aware table holds, and what it says."""
    heads = ", ".join(
        f"{k} ({v[0]} positions/s, {v[1]} positions/s^2, base {v[2]} positions/s)"
        for k, v in HEADS.items()
    )
    text = (
        "Continuous serpentine only, on four heads set with `PS`/`TS`, `PA`/`TA` and `PB`/`TB` "
        f"through the driver's link before anything moves: {heads}. Rule's windows: the fine "
        'windows as the strategy plans them (`[fine] planner = "strategy"`); time-aware: the same '
        "wanted poses planned by `selscan.fine_sweeps.plan_sweeps` for that head (a "
        "session's default), with row windows only (planner "
        "`rows`) or with column windows too (`rows + columns`: `$RS` mode bit 2, value 4, "
        "docs/protocol.md 6.1); shape: the candidate the model chose; extra poses: fine poses "
        "swept through besides the wanted ones. All include the coarse raster (here at the "
        "coarse step, so that every plan is of the same wanted poses), measured on "
        "the emulator's clock; model / device is the time-aware plan's prediction over its "
        "measurement. Bound: `lower_bound` of the session's rasters (coarse and fine). Floor: "
        "the coarse raster plus every wanted fine pose at the fine sweep's speed "
        "(`min(PS, step / 1 ms)`), no ramp, turn or move: what no plan of these poses beats."
    )
    if any(r.columns_s is not None for r in rows):
        text += (
            " Columns (model) and segmented rows are the model's prices of `--shapes` "
            "(`selscan.sweep_shapes`); segmented rows have no command: estimate, and bound "
            "with every gap free."
        )
    for planner in PLANNERS:
        mine = [r for r in rows if r.planner == planner]
        if not mine:
            continue
        timed = [100 * r.timed_s / r.dense_s for r in mine]
        gain = [r.completeness[2] - r.completeness[1] for r in mine]
        met = [
            f"{r.object} ({r.head})"
            for r in mine
            if r.timed_s <= 0.4 * r.dense_s and r.completeness[2] >= r.completeness[0] - 3
        ]
        text += (
            f" **{planner}**: {min(timed):.0f}-{max(timed):.0f} % of dense, feature "
            f"completeness {min(gain):+.1f} to {max(gain):+.1f} points against the rule's "
            "windows; the "
            f"target (at most 40 % of dense within 3 points) met on {len(met)} of {len(mine)} "
            "object-head pairs" + (f": {', '.join(met)}" if met else "") + "."
        )
    today = [100 * r.today_s / r.dense_s for r in rows]
    floor = [100 * r.floor_s / r.dense_s for r in rows]
    bound = [r.timed_s / r.bound_s for r in rows]
    if rows:
        text += (
            f" The rule's windows: {min(today):.0f}-{max(today):.0f} % of dense. The time-aware "
            f"session takes {min(bound):.1f}-{max(bound):.1f}x its lower bound. The floor lies "
            f"at {min(floor):.0f}-{max(floor):.0f} % of dense: where it is above 40 %, the "
            "regions want too many fine poses for the target, whatever the sweeps."
        )
    return text


def intro(setup: svu.Setup, command: str, elapsed: float, rows: Sequence[Measured]) -> str:
    """What was run and what the columns mean."""
    worst = max((r.worst_raster for r in rows), default=0.0)
    return (
        f"Made by `{command}` ({elapsed:.0f} s on this machine). Range noise "
        f"{NOISE.replace(',', ' mm + ')} ppm, seed {setup.seed}; the steps of "
        f"`selective_vs_uniform.py`: coarse {setup.coarse_step:.4f} deg, fine and dense "
        f"{setup.fine_step:.4f} deg, margin {setup.margin:.4f} deg ({setup.coarse_pos}, "
        f"{setup.fine_pos} and {setup.margin / svu.RESOLUTION_DEG:.3g} head positions). "
        f"Selective: the default session (`{STRATEGY}`, one level, converged GNG map, the "
        "time-aware fine plan), coarse stage included: in two passes (`[coarse] two_pass`: "
        "every other row, then the rows between only where the first pass's rows show a cue, "
        '`[coarse] second_pass = "cues"`, and probe columns through the gaps of the first '
        "pass's rows, `[coarse] probe_gaps`), and in continuous "
        "mode its rows shot at the fine pan step (`[coarse] dense_rows`: free, and the fine "
        "level skips those poses). Both clouds of a row scan as a session "
        "does: at the top speed `PU` (2900 positions/s, 149.1 deg/s) with the head's factory "
        "acceleration (2000 positions/s^2) and base speed (1000 positions/s: an axis starts "
        "and stops at it without a ramp), in stop-and-shoot (`$RS` mode 0) or continuous "
        "serpentine (mode 3, a session's default). A 1 kHz rangefinder, 5 ms settle. "
        "Device s: the "
        "emulated head's clock (`$CK`), summed over the rasters; model s: "
        "`selscan.device_time.plan_time` of the same rasters in the same order, from what the "
        "head reports (`PR TR PS TS PA TA PU TU PB TB`); worst raster: the largest error of "
        "the model "
        f"on any single raster of the row ({100 * worst:.2g} % over the whole table); moves: "
        "the model's share of the device "
        "seconds spent moving to each raster's first point and between its rows (the rest is "
        "the rows: steps, settles and shots, or the sweep). Of which coarse: the selective "
        "session's coarse stage, both passes. Bound: the "
        "rays at 1 kHz (shots) and the path of the rows at the top speed `PU` = 2900 "
        "positions/s without ramps (travel); device / bound is the device seconds over the "
        "larger. Feature completeness at tau = 0.25 % D, as in `Selective vs uniform`."
    )


if __name__ == "__main__":
    raise SystemExit(main())
