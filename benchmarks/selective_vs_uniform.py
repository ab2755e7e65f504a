"""Does selective scanning pay? Each ROI strategy against uniform rasters, on ground truth.

For every built-in scene, and every mesh in ``../shared/meshes`` when that folder is present
(placed like ``sim-device --place auto`` at a toy-object size), at two range-noise levels:

- the selective model of every ROI strategy, with the GNG map (as ``selscan run`` builds it)
  and with the paper's NG baseline map (same node count) as the selector's input: a coarse
  raster, the map, the strategy's cells, one fine level, the merged model (rule ``replace``);
- a dense uniform raster of the same window at the fine step;
- a uniform raster with the same number of points as each selective model (its step found in
  two tries from the dense count);

all acquired through the serial driver on the in-process emulator (``scansim://``) and scored
with :mod:`selscan.evaluation` (tau = 0.25 % of the bounding-box diagonal D). It prints one
markdown table per noise level and writes them to ``docs/results.md``, section
``## Selective vs uniform``, with the targets and whether each object met them.

Run ``python benchmarks/selective_vs_uniform.py`` (minutes), ``--quick`` for a smoke run
(one scene, coarser ground truth, no file written unless ``--write``).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from controller.artifacts import limits_of
from controller.coarse_passes import second_pass_cues
from controller.coarse_rows import coarse_raster_on
from controller.config import GNGConfig, validate_config
from controller.modelling import train_scan_map
from controller.stage_time import session_scans, timing_under
from drivers.interface import DeviceInfo, ScanSettings
from drivers.registry import create_driver
from selscan.coarse_fill import fill_rows, first_pass, second_pass
from selscan.device_grid import AxisSteps, SessionGrid
from selscan.device_time import Pose, plan_time
from selscan.evaluation import GroundTruth, evaluate_cloud
from selscan.fill_cues import FillCues, cue_rows
from selscan.fine_sweeps import sweep_regions
from selscan.gap_probes import probe_columns, unseen
from selscan.geometry import points_from_polar, polar_from_points
from selscan.merge import merge_clouds
from selscan.neural_gas import NGParams, train_ng
from selscan.planning import AngularLimits, GridOrigin, Plan
from selscan.scan_cloud import ScanCloud
from selscan.selection import available_strategies, make_strategy
from selscan.strategies.base import MapModel, SelectionRequest
from selscan.sweep_plan import FineGrid
from selscan.windows import ScanWindow
from sim_device.generated_scenes import GENERATED
from sim_device.placement import auto_place, export_ply
from sim_device.scene import Mesh, read_mesh
from sim_device.scenes import SCENES, build_scene
from sim_device.urlhandler import register_url_handler

ROOT = Path(__file__).resolve().parents[1]
MESH_DIR = ROOT.parent / "shared" / "meshes"
RESULTS = ROOT / "docs" / "results.md"
SECTION = "## Selective vs uniform"
TAU = 0.0025
#: Toy-object placement of the shared meshes: 0.4 m diagonal, 0.6 m ahead, where the 0.1 deg
#: fine step (1.05 mm apart) resolves tau = 0.25 % D = 1 mm.
MESH_SIZE_M, MESH_DISTANCE_M = 0.4, 0.6
NOISE_LEVELS = {"tau": "0.2,0", "default": "0.5,100"}
#: Seeds of every generated kind (``sim_device.generated_scenes``) the benchmark runs.
GENERATED_SEEDS = (0, 1, 2)
#: Seeds held out of design (``--held-out`` adds them): objects no threshold was chosen on.
HELD_OUT_SEEDS = (3, 4, 5)
#: ``range_noise_m=auto`` in a rule spec stands for the run's own range noise (its mm part).
AUTO_NOISE = "range_noise_m=auto"
DEFAULT_STRATEGY = "gng_edges"
#: The rules compared by default: one fine level, then the two-level plan of each cell rule.
DEFAULT_RULES = (
    "paper",
    "range_edges",
    "gng_edges",
    "refine_edges",
    "range_edges@2",
    "gng_edges@2",
    "refine_edges@2",
)


#: The emulated head's axis resolution (185.1428 arc-seconds, a common PTU figure): steps are
#: whole numbers of positions, since the driver rounds a step to whole positions and keeps the
#: row and column counts (a 0.5 deg step would really be 0.514 deg).
RESOLUTION_DEG = 185.1428 / 3600
#: Margin around each cell in head positions: half a coarse step.
MARGIN_POS = 5


@dataclass(frozen=True)
class Setup:
    """Steps (whole positions of the head) and margins of every run."""

    coarse_pos: int = 10
    fine_pos: int = 2
    margin: float = MARGIN_POS * RESOLUTION_DEG
    seed: int = 7
    max_samples: int = 1_000_000
    #: The coarse raster in two passes (:mod:`selscan.coarse_fill`), as a session shoots it.
    two_pass: bool = True
    #: With two passes, probe columns through the first pass's gaps (:mod:`selscan.gap_probes`).
    probe_gaps: bool = True
    #: Where the second pass shoots the rows between (a session's ``[coarse] second_pass``).
    second_pass: str = "cues"

    @property
    def coarse_step(self) -> float:
        """Coarse raster step, degrees (0.514)."""
        return self.coarse_pos * RESOLUTION_DEG

    @property
    def fine_step(self) -> float:
        """Fine and dense raster step, degrees (0.103)."""
        return self.fine_pos * RESOLUTION_DEG


@dataclass
class Row:
    """One cloud's figures."""

    label: str
    points: int
    rays: int
    seconds: float
    completeness: float
    feature_completeness: float
    fdr: float


@dataclass
class ObjectResult:
    """Every row of one object, and the dense/selective points for the targets."""

    name: str
    rows: list[Row] = field(default_factory=list)

    def row(self, label: str) -> Row:
        return next(r for r in self.rows if r.label == label)


# --------------------------------------------------------------------------- the world


def objects(
    quick: bool, only: Sequence[str], mesh_dir: Path = MESH_DIR, held_out: bool = False
) -> Iterator[tuple[str, Mesh, str]]:
    """(name, mesh in the scanner frame, scansim option naming it) of every object; with
    ``held_out``, the held-out seeds of every generated kind too."""
    names = list(SCENES) if not quick or only else ["figurine"]
    if not quick:
        seeds = (*GENERATED_SEEDS, *(HELD_OUT_SEEDS if held_out else ()))
        names += [f"{family}:{seed}" for family in GENERATED for seed in seeds]
    # Any other seed of a generated kind, when named: objects held out of the benchmark.
    names += [n for n in only if n not in names and n.partition(":")[0] in GENERATED]
    for name in names:
        if not only or name in only:
            yield name, build_scene(name), f"scene={name}"
    if (quick and not only) or not mesh_dir.is_dir():
        return
    tmp = Path(tempfile.mkdtemp(prefix="selscan-bench-"))
    for path in sorted(mesh_dir.glob("*")):
        if path.suffix.lower() not in (".obj", ".ply", ".stl", ".off") or (
            only and path.stem not in only
        ):
            continue
        placed = auto_place(read_mesh(path), MESH_SIZE_M, MESH_DISTANCE_M).mesh
        out = export_ply(placed, tmp / f"{path.stem}.ply")
        yield path.stem, placed, f"mesh={out}"


def coarse_window(mesh: Mesh, step: float) -> ScanWindow:
    """The mesh's pan/tilt extent plus two coarse steps, on the coarse grid (from 0)."""
    pan, tilt, _ = polar_from_points(np.asarray(mesh.vertices, dtype=np.float64))
    lo_p = step * (math.floor(pan.min() / step) - 2)
    hi_p = step * (math.ceil(pan.max() / step) + 2)
    lo_t = step * (math.floor(tilt.min() / step) - 2)
    hi_t = step * (math.ceil(tilt.max() / step) + 2)
    return ScanWindow.square((lo_p, hi_p), (lo_t, hi_t), step)


def session_settings(info: DeviceInfo, mode_bits: int | None = None) -> ScanSettings:
    """The fine stage's scan settings of a session with no ``[scan]`` table on this head; with
    ``mode_bits``, of one whose driver option ``mode`` is those bits (0: stop-and-shoot)."""
    options = {} if mode_bits is None else {"driver": {"options": {"mode": mode_bits}}}
    return session_scans(validate_config(options), info)["fine"]


class Scanner:
    """The serial driver on an in-process emulator, counting rays and device seconds.

    ``scan`` is how its rasters run: ``session`` (the default) as a session with no ``[scan]``
    table scans on this head (continuous serpentine at the top speed, the head's own
    acceleration), or the ``$RS`` mode bits of the driver option ``mode`` (0: stop-and-shoot).
    """

    def __init__(self, url: str, scan: str | int = "session") -> None:
        mode = scan if isinstance(scan, int) else None
        self.driver = create_driver("serial", url, {"mode": mode} if mode else None)
        self.info = self.driver.open()
        self.limits: AngularLimits = limits_of(self.info)
        settings = session_settings(self.info, mode)
        self.settings = settings
        self.driver.set_scan(settings)
        if self.info.timing is None:
            raise RuntimeError("the emulated head reports no timing")
        self.head_timing = timing_under(self.info.timing, settings)
        self.mode_bits = settings.mode_bits
        self.pose: Pose = (0, 0)  # where the head stands after the last raster (model)

    def close(self) -> None:
        self.driver.close()

    def stand_at(self, pose: Pose) -> None:
        """Move the head to ``pose`` (positions) uncounted: a level's rasters start where a
        session's previous stage left it, not where another cloud of the benchmark did."""
        t = self.head_timing
        self.driver.move_to(pose[0] * t.pan.deg_per_pos, pose[1] * t.tilt.deg_per_pos)
        self.pose = pose

    def raster(self, window: ScanWindow) -> tuple[ScanCloud, float]:
        """One raster: its cloud (misses included) and its device seconds."""
        before = self.driver.device_seconds()
        blocks = list(self.driver.raster(window))
        seconds = self.driver.device_seconds() - before
        self.pose = plan_time([window], self.head_timing, self.mode_bits, self.pose).end
        pan = np.concatenate([b.pan_deg for b in blocks]).astype(np.float64)
        tilt = np.concatenate([b.tilt_deg for b in blocks]).astype(np.float64)
        rng = np.concatenate([b.range_m for b in blocks]).astype(np.float64)
        pts = points_from_polar(pan, tilt, rng).reshape(-1, 3)
        return ScanCloud(window.pan_step_deg, pan, tilt, rng, pts, window.tilt_step_deg), seconds


# --------------------------------------------------------------------------- the runs


@dataclass(frozen=True)
class CoarseScan:
    """The coarse raster as a session shoots it (:mod:`controller.coarse_rows`): ``cloud`` on
    the coarse grid, for the map and the strategies; ``full``, every shot, for the merge (its
    rows at the fine pan step in continuous mode); the raster planned, the rasters shot (its
    two passes, :mod:`selscan.coarse_fill`, or the raster itself) and what they cost."""

    cloud: ScanCloud
    full: ScanCloud
    raster: ScanWindow
    seconds: float
    end: Pose
    shot: tuple[ScanWindow, ...] = ()
    probes: ScanCloud | None = None

    @property
    def rasters(self) -> tuple[ScanWindow, ...]:
        """The rasters the head ran, in order."""
        return self.shot or (self.raster,)

    @property
    def cost(self) -> tuple[int, float]:
        """Rays and device seconds."""
        return sum(w.n_points for w in self.rasters), self.seconds


def first_step(strategy: str, setup: Setup) -> float:
    """The step of a rule spec's first fine level (``NAME@K``: ``K`` x the fine step)."""
    ratio = strategy.partition("@")[2].partition("m")[0]
    return int(ratio) * setup.fine_step if ratio else setup.fine_step


#: The first pass's cues of ``refine_edges`` with its defaults (a session's default rule).
EDGE_CUES = FillCues()


def fill_cues_of(spec: str, setup: Setup | None = None) -> FillCues | None:
    """The cues a session with rule ``spec`` (``NAME:options@K``; its first level's rule)
    reads the coarse stage's first pass with, None where it shoots the rows between wherever
    the first pass returned (``--second-pass returns``, or a rule whose cues the first pass
    cannot stand in for: :func:`selscan.fill_cues.fill_cues_for`)."""
    name, options = parse_spec(spec.partition("@")[0].split("|")[0])
    second = "cues" if setup is None else setup.second_pass
    roi = {"strategy": name, "options": options}
    return second_pass_cues(validate_config({"coarse": {"second_pass": second}, "roi": roi}))


def coarse_scan(
    scanner: Scanner,
    window: ScanWindow,
    setup: Setup,
    level_one_step: float | None = None,
    cues: FillCues | None = EDGE_CUES,
) -> CoarseScan:
    """The coarse raster of ``window`` as a session with the default config shoots it, its
    first fine level at ``level_one_step`` (default: the fine step), the rows between of its
    second pass where its first pass shows ``cues`` (default: ``refine_edges``'), or wherever
    the first pass returned where ``cues`` is None (:func:`fill_cues_of`)."""
    res = scanner.info.pan.resolution_deg
    step = setup.fine_step if level_one_step is None else level_one_step
    fine = AxisSteps(step, step)
    grid = SessionGrid(res, scanner.info.tilt.resolution_deg, window, (fine,))
    config = validate_config({})
    raster, factor = coarse_raster_on(config, grid, scanner.info, scanner.settings)
    first = first_pass(raster) if setup.two_pass else None
    probes: ScanCloud | None = None
    if first is None:
        full, seconds = scanner.raster(raster)
        shot: tuple[ScanWindow, ...] = (raster,)
    else:
        one, seconds = scanner.raster(first)
        shots = (one.pan_deg, one.tilt_deg, one.valid)
        column = window.pan_step_deg
        if cues is not None:  # as a session's [coarse] second_pass (fill_cues_of)
            wanted = cue_rows(raster, column, one, cues)
        else:
            wanted = fill_rows(raster, column, *shots)
        fills = second_pass(raster, wanted, scanner.head_timing, scanner.mode_bits)
        if setup.probe_gaps:  # as a session's [coarse] probe_gaps
            fills += probe_columns(grid.coarse_window, shots, step, step)
        clouds, columns = [one], []
        for w in fills:
            cloud, s = scanner.raster(w)
            (columns if w.by_columns else clouds).append(cloud)
            seconds += s
        union = union_cloud(clouds, raster.pan_step_deg).in_raster_order()  # as a session's
        full = replace(union, tilt_step_deg=raster.tilt_step_deg)
        shot = (first, *fills)
        if columns:  # less the shots where the columns cross the rows, as a session's
            probes = union_cloud(columns, step)
            probes = probes.subset(
                unseen(probes.pan_deg, probes.tilt_deg, full.pan_deg, full.tilt_deg)
            )
    cloud = full.every_nth_column(factor, raster.pan_min_deg) if factor > 1 else full
    return CoarseScan(cloud, full, raster, seconds, scanner.pose, shot, probes)


@dataclass(frozen=True)
class Acquired:
    """A cloud and what it cost."""

    points: np.ndarray
    rays: int
    seconds: float


def train_maps(scan: ScanCloud, seed: int) -> dict[str, MapModel]:
    """The GNG map (the session's settings) and an NG map of the same size."""
    # The session's own function and stream: train_source_map seeds (seed, level 1, roi -1 + 1),
    # and a trailing 0 leaves numpy's seed sequence as (seed, 1).
    trained = train_scan_map(GNGConfig(), scan, np.random.default_rng([seed, 1]))
    if trained is None:
        raise ValueError(f"the coarse scan has too few returns for a map ({int(scan.valid.sum())})")
    gng = trained.model
    pts = gng.normalization.apply(scan.points[gng.trained_on])
    ng = train_ng(pts, NGParams(n_nodes=gng.neural_map.size), np.random.default_rng([seed, 2]))
    return {"GNG": gng, "NG": MapModel(ng, gng.normalization, gng.trained_on)}


def selective(
    scanner: Scanner,
    shot: CoarseScan,
    model: MapModel,
    strategy: str,
    setup: Setup,
    cache: dict[tuple[ScanWindow, ...], list[tuple[ScanCloud, float]]],
) -> Acquired:
    """The fine levels of ``strategy`` on ``model``, merged with the coarse cloud.

    The first level starts where the coarse raster left the head, as a session's does, and
    leaves out the poses the coarse rows shot at its step. ``shot`` must be the coarse raster
    a session with this rule's first step shoots (:func:`coarse_scan`, :func:`first_step`).

    ``NAME`` is one fine level at the fine step; ``NAME@K`` is two: the first at ``K`` x the
    fine step on the rule's cells of the coarse scan, the second at the fine step on the
    rule's cells of the first level's cloud, with the same margin as the first (as a session
    with ``levels = 2`` plans; ``NAME@KmF``: ``F`` x the first level's step instead).
    ``A|B@K`` selects with rule ``A`` on the coarse scan and ``B`` on the first level (each
    ``name`` or ``name:key=value,...``); a session uses one rule at every level.
    """
    coarse = shot.cloud
    origin = GridOrigin(shot.raster.pan_min_deg, shot.raster.tilt_min_deg)
    spec, _, ratio = strategy.partition("@")
    rules = [make_strategy(*parse_spec(part)) for part in spec.split("|")]
    factor, _, cells = ratio.partition("m")
    steps = [setup.fine_step] if not ratio else [int(factor) * setup.fine_step, setup.fine_step]
    second = float(cells) * steps[0] if cells else setup.margin
    margins = [setup.margin] if not ratio else [setup.margin, second]
    rows = tuple(w for w in shot.rasters if not w.by_columns)
    parts = [shot.full.at_level(0, -1, rows)]
    if shot.probes is not None:
        parts.append(shot.probes.at_level(0, -1, tuple(w for w in shot.rasters if w.by_columns)))
    rays, seconds = shot.cost
    source = coarse
    pose = shot.end
    for level, (step, margin) in enumerate(zip(steps, margins, strict=True), start=1):
        grid = FineGrid(origin.pan_deg, origin.tilt_deg, step, step)
        dense_rows = level == 1 and bool(np.isclose(shot.raster.pan_step_deg, step))
        shots = shot.full if dense_rows and shot.full is not shot.cloud else None
        probes = shot.probes if level == 1 else None
        request = SelectionRequest(
            origin, scanner.limits, step, margin, 4, row_shots=shots, probe_shots=probes
        )
        rule = rules[min(level, len(rules)) - 1]
        planned = rule.select(source, model, request).plan
        # The poses the coarse stage shot at this level's step: its rows when shot at it, and
        # its probe columns (always at level 1's steps), as a session's measured_poses.
        shot_here = [w for w in shot.rasters if (dense_rows or w.by_columns) and level == 1]
        measured = np.concatenate([grid.poses_of(w) for w in shot_here]) if shot_here else None
        start = pose
        windows, pose = planned_windows(planned, grid, scanner, pose, measured)
        if windows not in cache:
            scanner.stand_at(start)  # where the session's previous stage left the head
            cache[windows] = [scanner.raster(w) for w in windows]
        fine = cache[windows]
        parts += [c.at_level(level, 0, (w,)) for (c, _), w in zip(fine, windows, strict=True)]
        rays += sum(w.n_points for w in windows)
        seconds += sum(s for _, s in fine)
        source = union_cloud([c for c, _ in fine], step)
        if source.pan_deg.size == 0:
            break
    merged = merge_clouds(parts, "replace")
    return Acquired(merged.points, rays, seconds)


def planned_windows(
    plan: Plan,
    grid: FineGrid,
    scanner: Scanner,
    start: Pose,
    measured: np.ndarray | None = None,
) -> tuple[tuple[ScanWindow, ...], Pose]:
    """A level's windows in scan order, shaped by their device time as a session's are, and
    where they leave the head.

    ``[fine] planner = "time_aware"``, a session's default: the poses of the strategy's
    ``plan`` swept by :func:`selscan.fine_sweeps.sweep_regions` on the scanner's head from
    ``start`` (a session's first level starts where the coarse stage ended), less the
    ``measured`` poses (grid indices the coarse rows shot).
    """
    columns = scanner.info.scans_columns  # as a session's [fine] columns = true
    swept = sweep_regions(
        plan,
        grid,
        scanner.head_timing,
        scanner.mode_bits,
        start,
        columns=columns,
        measured=measured,
    )
    windows = tuple(pw.window for pw in swept.plan.windows)
    return windows, plan_time(windows, scanner.head_timing, scanner.mode_bits, start).end


def union_cloud(clouds: Sequence[ScanCloud], step: float) -> ScanCloud:
    """The windows of one level as one scan (they share the level's grid)."""
    if not clouds:
        empty = np.zeros(0)
        return ScanCloud(step, empty, empty, empty, np.zeros((0, 3)))
    return ScanCloud(
        step,
        np.concatenate([c.pan_deg for c in clouds]),
        np.concatenate([c.tilt_deg for c in clouds]),
        np.concatenate([c.range_m for c in clouds]),
        np.concatenate([c.points for c in clouds]),
    )


def parse_spec(spec: str) -> tuple[str, dict[str, object]]:
    """``name`` or ``name:key=value,key=value`` (values as float, int or bool)."""
    name, _, rest = spec.partition(":")
    options: dict[str, object] = {}
    for item in filter(None, rest.split(",")):
        key, _, raw = item.partition("=")
        value: object = raw
        if raw in ("true", "false"):
            value = raw == "true"
        else:
            try:
                value = int(raw)
            except ValueError:
                try:
                    value = float(raw)
                except ValueError:
                    value = raw  # a word (``auto``), resolved by the caller
        options[key] = value
    return name, options


def uniform(
    scanner: Scanner,
    window: ScanWindow,
    pan_pos: int,
    tilt_pos: int,
    cache: dict[tuple[int, int], Acquired] | None = None,
) -> Acquired:
    """A uniform raster of ``window`` with steps of whole positions (from ``cache`` when
    that raster was taken already: the emulator's noise is per pose, so it is the same)."""
    if cache is not None and (pan_pos, tilt_pos) in cache:
        return cache[(pan_pos, tilt_pos)]
    w = ScanWindow(
        window.pan_min_deg,
        window.pan_max_deg,
        window.tilt_min_deg,
        window.tilt_max_deg,
        pan_pos * RESOLUTION_DEG,
        tilt_pos * RESOLUTION_DEG,
    )
    scan, seconds = scanner.raster(w)
    acquired = Acquired(scan.points[scan.valid], w.n_points, seconds)
    if cache is not None:
        cache[(pan_pos, tilt_pos)] = acquired
    return acquired


def uniform_like(
    scanner: Scanner,
    window: ScanWindow,
    dense: Acquired,
    fine_pos: int,
    target: int,
    cache: dict[tuple[int, int], Acquired] | None = None,
) -> Acquired:
    """The uniform raster whose point count is nearest ``target``.

    Steps are whole positions, so the counts come in quanta: square and nearly square steps
    (``k x k``, ``k x k+1``) are tried around the predicted one and the nearest count wins.
    """
    ratio = dense.points.shape[0] / max(target, 1)  # ~ (k_pan * k_tilt) / fine_pos**2
    guess = fine_pos * math.sqrt(ratio)
    pairs = {
        (a, b)
        for k in range(max(fine_pos, math.floor(guess) - 1), math.ceil(guess) + 2)
        for a, b in ((k, k), (k, k + 1), (k + 1, k))
        if a >= fine_pos and b >= fine_pos and (a, b) != (fine_pos, fine_pos)
    }
    ranked = sorted(pairs, key=lambda ab: abs(math.log(ab[0] * ab[1] / fine_pos**2 / ratio)))
    tries = [uniform(scanner, window, a, b, cache) for a, b in ranked[:3]]
    return min(tries, key=lambda a: abs(math.log(max(a.points.shape[0], 1) / max(target, 1))))


def score(label: str, acq: Acquired, truth: GroundTruth) -> Row:
    """Figures of one cloud."""
    ev = evaluate_cloud(acq.points, truth)
    at = ev.at(TAU)
    return Row(
        label,
        int(acq.points.shape[0]),
        acq.rays,
        acq.seconds,
        100 * at.completeness,
        100 * at.feature_completeness,
        ev.feature_density_ratio,
    )


@dataclass(frozen=True)
class RunFlags:
    """Which comparisons to run (all by default)."""

    uniform: bool = True
    ng: bool = True


def run_object(
    name: str,
    mesh: Mesh,
    source: str,
    noise: str,
    strategies: Sequence[str],
    setup: Setup,
    flags: RunFlags,
) -> ObjectResult:
    """Every cloud of one object at one noise level."""
    truth = GroundTruth(mesh.vertices, mesh.triangles, seed=0, max_samples=setup.max_samples)
    window = coarse_window(mesh, setup.coarse_step)
    scanner = Scanner(f"scansim://?{source}&seed={setup.seed}&noise={noise}")
    result = ObjectResult(name)
    try:
        default = (setup.fine_step, fill_cues_of("refine_edges", setup))
        shots = {default: coarse_scan(scanner, window, setup, *default)}
        maps = {default: train_maps(shots[default].cloud, setup.seed)}
        if not math.isclose(scanner.info.pan.resolution_deg, RESOLUTION_DEG, rel_tol=1e-6):
            raise RuntimeError(f"the head's resolution is not {RESOLUTION_DEG} deg")
        dense = uniform(scanner, window, setup.fine_pos, setup.fine_pos)
        result.rows.append(score("dense uniform", dense, truth))
        cache: dict[tuple[ScanWindow, ...], list[tuple[ScanCloud, float]]] = {}
        uniforms: dict[tuple[int, int], Acquired] = {}
        noise_m = float(noise.split(",")[0]) / 1000
        for map_name in maps[default]:
            for spec in strategies:
                strategy = spec.replace(AUTO_NOISE, f"range_noise_m={noise_m:g}")
                if map_name == "NG" and not flags.ng:
                    continue
                if map_name == "NG" and strategy.startswith(
                    ("range_edges", "refine_edges", "refine_curvature", "refine_bands")
                ):
                    continue  # it reads no map: the same windows as with GNG
                key = (first_step(strategy, setup), fill_cues_of(strategy, setup))
                if key not in shots:  # noise is per pose: the same poses, the same returns
                    shots[key] = coarse_scan(scanner, window, setup, *key)
                    maps[key] = train_maps(shots[key].cloud, setup.seed)
                model = maps[key][map_name]
                sel = selective(scanner, shots[key], model, strategy, setup, cache)
                label = f"{spec} ({map_name})"
                result.rows.append(score(label, sel, truth))
                if not flags.uniform:
                    continue
                same = uniform_like(
                    scanner, window, dense, setup.fine_pos, int(sel.points.shape[0]), uniforms
                )
                result.rows.append(score(f"uniform = {label}", same, truth))
    finally:
        scanner.close()
    return result


# --------------------------------------------------------------------------- the report


def share_target(name: str) -> float:
    """Issue 12's cap on the dense points (and device seconds) for an object of this kind."""
    family = name.partition(":")[0]
    return {"keys": 0.7, "dome": 0.1}.get(family, 0.4)


def verdict(result: ObjectResult, strategy: str, map_name: str = "GNG") -> tuple[str, bool, bool]:
    """Issue 12's targets for ``strategy`` on one object, as text and flags.

    Target 1: at least 5 points above the equal-count uniform raster wherever the rule rescans
    at most 60 % of the dense points (met by default above that). Target 2: within 3 points of
    dense feature completeness with at most :func:`share_target` of the dense points and device
    seconds (the featureless dome: its points only).
    """
    dense = result.row("dense uniform")
    sel = result.row(f"{strategy} ({map_name})")
    same = result.row(f"uniform = {strategy} ({map_name})")
    gain = sel.feature_completeness - same.feature_completeness
    share = sel.points / dense.points
    time_share = sel.seconds / dense.seconds
    cap = share_target(result.name)
    t1 = gain >= 5.0 or share > 0.6
    dome = result.name.startswith("dome")
    t2 = share <= cap and (dome or time_share <= cap)
    if not dome:
        t2 = t2 and sel.feature_completeness >= dense.feature_completeness - 3.0
    text = (
        f"| {result.name} | {sel.feature_completeness:.1f} vs {same.feature_completeness:.1f} "
        f"({gain:+.1f}) | {'yes' if t1 else 'no'} | {100 * share:.0f} % of points, "
        f"{100 * time_share:.0f} % of seconds (cap {100 * cap:.0f} %), "
        f"{sel.feature_completeness:.1f} vs dense {dense.feature_completeness:.1f} | "
        f"{'yes' if t2 else 'no'} |"
    )
    return text, t1, t2


def md_cell(text: str) -> str:
    """``text`` safe in a markdown table cell (a per-level rule ``A|B`` holds a bar)."""
    return text.replace("|", "\\|")


def table(results: Sequence[ObjectResult]) -> list[str]:
    """The markdown table of every row."""
    lines = [
        "| object | cloud | points | rays | device s | completeness % | feature compl. % | FDR |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for res in results:
        for r in res.rows:
            lines.append(
                f"| {res.name} | {md_cell(r.label)} | {r.points:,} | {r.rays:,} | "
                f"{r.seconds:.1f} | "
                f"{r.completeness:.1f} | {r.feature_completeness:.1f} | {r.fdr:.2f} |"
            )
    return lines


def targets(results: Sequence[ObjectResult], strategies: Sequence[str]) -> list[str]:
    """Per strategy: the two targets on every object, and how many objects met them."""
    lines: list[str] = []
    for strategy in strategies:
        lines += [
            "",
            f"Targets, `{strategy}` with the GNG map:",
            "",
            "| object | feature compl. vs uniform at equal points | >= +5 (or > 60 %) | "
            "points, seconds, feature compl. vs dense | within cap and 3 points |",
            "|---|---|---|---|---|",
        ]
        miss1: list[str] = []
        miss2: list[str] = []
        for res in results:
            text, t1, t2 = verdict(res, strategy)
            lines.append(text)
            sel, dense = res.row(f"{strategy} (GNG)"), res.row("dense uniform")
            same = res.row(f"uniform = {strategy} (GNG)")
            if not t1:
                gain = sel.feature_completeness - same.feature_completeness
                miss1.append(f"{res.name} ({gain:+.1f})")
            if not t2:
                short = sel.feature_completeness - dense.feature_completeness
                miss2.append(f"{res.name} ({100 * sel.points / dense.points:.0f} %, {short:+.1f})")
        n = len(results)
        lines.append("")
        lines.append(
            f"`{strategy}`: target 1 met on {n - len(miss1)} of {n} objects"
            + (f", missed on {', '.join(miss1)}" if miss1 else "")
            + f"; target 2 met on {n - len(miss2)} of {n}"
            + (f", missed on {', '.join(miss2)} (points as share of dense, gap)" if miss2 else "")
            + "."
        )
    return lines


def summary(results: Sequence[ObjectResult], strategies: Sequence[str]) -> list[str]:
    """One line per strategy and map: targets met, median gain over uniform, median share."""
    lines = [
        "| rule (map) | target 1 met | target 2 met | median feature compl. gain over "
        "uniform at equal points | median points, share of dense |",
        "|---|---:|---:|---:|---:|",
    ]
    for map_name in ("GNG", "NG"):
        for strategy in strategies:
            label = f"{strategy} ({map_name})"
            have = [r for r in results if any(row.label == label for row in r.rows)]
            if not have or not all(
                any(w.label == f"uniform = {label}" for w in r.rows) for r in have
            ):
                continue
            flags = [verdict(r, strategy, map_name) for r in have]
            gains = [
                r.row(label).feature_completeness - r.row(f"uniform = {label}").feature_completeness
                for r in have
            ]
            shares = [r.row(label).points / r.row("dense uniform").points for r in have]
            lines.append(
                f"| `{md_cell(strategy)}` ({map_name}) | "
                f"{sum(f[1] for f in flags)} of {len(have)} | "
                f"{sum(f[2] for f in flags)} of {len(have)} | {np.median(gains):+.1f} | "
                f"{100 * np.median(shares):.0f} % |"
            )
    return lines


def write_section(text: str) -> None:
    """Replace (or append) this benchmark's section of ``docs/results.md``."""
    old = RESULTS.read_text() if RESULTS.exists() else "# Results\n"
    pattern = re.compile(rf"^{re.escape(SECTION)}\n.*?(?=^## |\Z)", re.S | re.M)
    if pattern.search(old):
        new = pattern.sub(lambda _: text, old)
    else:
        new = old.rstrip("\n") + "\n\n" + text
    RESULTS.write_text(new)


def command_line(args: argparse.Namespace, default: Setup) -> str:
    """The command that reproduces this run, its non-default options spelled out."""
    command = "python benchmarks/selective_vs_uniform.py" + (" --quick" if args.quick else "")
    if args.objects:
        command += f" --objects {args.objects}"
    if args.held_out:
        command += " --held-out"
    if args.noise != "tau,default":
        command += f" --noise {args.noise}"
    for flag, value, usual in (
        ("--coarse-pos", args.coarse_pos, default.coarse_pos),
        ("--seed", args.seed, default.seed),
        ("--margin-pos", args.margin_pos, MARGIN_POS),
    ):
        if value != usual:
            command += f" {flag} {value}"
    if args.margin is not None:
        command += f" --margin {args.margin:g}"
    if args.one_pass:
        command += " --one-pass"
    if args.no_probes:
        command += " --no-probes"
    if args.second_pass != default.second_pass:
        command += f" --second-pass {args.second_pass}"
    if args.no_ng:
        command += " --no-ng"
    if args.no_uniform:
        command += " --no-uniform"
    if args.mesh_dir != MESH_DIR:
        command += f" --mesh-dir {args.mesh_dir}"
    if args.strategies != ";".join(DEFAULT_RULES):
        command += f" --strategies '{args.strategies}'"
    return command


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one scene, smaller ground truth")
    parser.add_argument(
        "--objects",
        default="",
        help="comma-separated scene/mesh names; any seed of a generated kind (keys:7)",
    )
    parser.add_argument(
        "--held-out",
        action="store_true",
        help=f"also seeds {', '.join(map(str, HELD_OUT_SEEDS))} of every generated kind",
    )
    parser.add_argument("--noise", default="tau,default", help="noise levels: tau, default")
    parser.add_argument(
        "--strategies",
        default=";".join(DEFAULT_RULES),
        help="strategies to compare, ';'-separated, each NAME or NAME:key=value,...",
    )
    parser.add_argument("--max-samples", type=int, help="cap on the ground-truth sample")
    parser.add_argument(
        "--mesh-dir",
        type=Path,
        default=MESH_DIR,
        help=f"folder of shared meshes (default {MESH_DIR}; from a git worktree, name it)",
    )
    margin = parser.add_mutually_exclusive_group()
    margin.add_argument("--margin", type=float, help="margin around each cell, degrees")
    margin.add_argument(
        "--margin-pos",
        type=int,
        default=MARGIN_POS,
        help=f"margin in head positions (default {MARGIN_POS}; exact, unlike degrees)",
    )
    parser.add_argument(
        "--coarse-pos", type=int, default=10, help="coarse step in head positions (default 10)"
    )
    parser.add_argument(
        "--seed", type=int, default=7, help="seed of the noise and the maps (default 7)"
    )
    parser.add_argument(
        "--one-pass",
        action="store_true",
        help="shoot the coarse raster in one pass (a session's [coarse] two_pass = false)",
    )
    parser.add_argument(
        "--no-probes",
        action="store_true",
        help="no probe columns in the second pass (a session's [coarse] probe_gaps = false)",
    )
    parser.add_argument(
        "--second-pass",
        choices=("cues", "returns"),
        default=Setup.second_pass,
        help="where the second pass shoots the rows between (a session's [coarse] second_pass)",
    )
    parser.add_argument("--no-uniform", action="store_true", help="skip equal-count uniforms")
    parser.add_argument("--no-ng", action="store_true", help="skip the NG selector")
    parser.add_argument("--write", action="store_true", help="write docs/results.md")
    parser.add_argument("--no-write", action="store_true", help="do not write docs/results.md")
    args = parser.parse_args(argv)
    default = Setup()
    setup = Setup(
        coarse_pos=args.coarse_pos,
        margin=args.margin if args.margin is not None else args.margin_pos * RESOLUTION_DEG,
        seed=args.seed,
        max_samples=args.max_samples or (200_000 if args.quick else default.max_samples),
        two_pass=not args.one_pass,
        probe_gaps=not args.no_probes,
        second_pass=args.second_pass,
    )
    if not setup.fine_pos < setup.coarse_pos:
        parser.error(f"--coarse-pos must exceed the fine step's {setup.fine_pos} positions")
    if args.quick and args.held_out:
        parser.error("--held-out adds seeds of the generated kinds, which --quick leaves out")
    register_url_handler()
    strategies = [s for s in args.strategies.split(";") if s]
    for spec in strategies:
        if any(
            parse_spec(part)[0] not in available_strategies()
            for part in spec.partition("@")[0].split("|")
        ):
            parser.error(f"unknown strategy {spec!r}; known: {', '.join(available_strategies())}")
    flags = RunFlags(not args.no_uniform, not args.no_ng)
    only = [o for o in args.objects.split(",") if o]
    for name in only:  # a misspelt object fails now, not after the others have run
        if name.partition(":")[0] in GENERATED or name in SCENES:
            try:
                build_scene(name)
            except ValueError as err:
                parser.error(str(err))
    levels = [n for n in args.noise.split(",") if n]
    started = time.perf_counter()
    sections: list[str] = []
    for level in levels:
        noise = NOISE_LEVELS[level]
        results = []
        for name, mesh, source in objects(args.quick, only, args.mesh_dir, args.held_out):
            t0 = time.perf_counter()
            results.append(run_object(name, mesh, source, noise, strategies, setup, flags))
            print(f"# {name} at noise {noise}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
            print("\n".join(table(results[-1:])[2:]), file=sys.stderr, flush=True)
        lines = [
            "",
            f"### Range noise {noise.replace(',', ' mm + ')} ppm"
            + (" (resolves tau)" if level == "tau" else " (the emulator's default)"),
            "",
            *(summary(results, strategies) if flags.uniform else []),
            *(targets(results, strategies) if flags.uniform else []),
            "",
            "Every cloud:",
            "",
            *table(results),
        ]
        print("\n".join(lines), flush=True)
        sections.append("\n".join(lines))
    command = command_line(args, default)
    elapsed = time.perf_counter() - started
    text = "\n".join([SECTION, "", TARGETS, "", intro(setup, command, elapsed), *sections, ""])
    text += "\n"
    if (args.write or not args.quick) and not args.no_write:
        write_section(text)
        print(f"wrote {RESULTS}", file=sys.stderr)
    return 0


TARGETS = (
    "The targets (issue 12, on every object): (1) at least 5 points of feature completeness "
    "at tau = 0.25 % D above a uniform raster with as many points, wherever the rule rescans "
    "at most 60 % of the dense points; (2) within 3 points of the dense raster's feature "
    "completeness with at most 40 % of its points and 40 % of its device seconds (in the "
    "same scan mode: continuous serpentine at the top speed with the head's factory "
    "acceleration, as a session scans by default); feature-dense objects (`keys:*`) 70 %; "
    "the featureless "
    "control (`dome:*`) at most 10 % of the dense points, scored on that alone. The default "
    "rule of `selscan run` is `refine_edges`; `paper` is the paper's rule, faithful "
    '(`docs/architecture.md`, "ROI strategies"). `range_noise_m=auto` gives a rule the '
    "run's own range noise (0.2 or 0.5 mm), as a session configured with its rangefinder's "
    "specification would. A uniform raster's feature completeness swings with the phase of "
    "its step against the features, so read a rule's gain over several objects, not one. "
    "`RULE@2` is a two-level plan: the first fine level at twice the fine step on the rule's "
    "cells of the coarse scan, the second at the fine step on the rule's cells of the first "
    "level's cloud (a session with `levels = 2`); its points, rays and device seconds count "
    "both levels."
)


#: What the second pass shoots, by ``--second-pass`` (a session's ``[coarse] second_pass``).
SECOND_PASS_WORDS = {
    "cues": (
        'only where the first pass\'s rows show a cue (`[coarse] second_pass = "cues"`: '
        "silhouettes, depth steps, creases at half the rule's angle, thin parts and gaps, at "
        "the first pass's spacing, one coarse column each side; `--second-pass returns` "
        "shoots them wherever the first returned)"
    ),
    "returns": "where the first returned (`--second-pass returns`)",
}


def intro(setup: Setup, command: str, elapsed: float) -> str:
    """What was run, how, and what the columns mean."""
    return (
        f"Made by `{command}` ({elapsed / 60:.0f} min on this machine). Coarse raster "
        f"{setup.coarse_step:.4f} deg, fine step {setup.fine_step:.4f} deg, margin "
        f"{setup.margin:.4f} deg: {setup.coarse_pos}, {setup.fine_pos} and "
        f"{setup.margin / RESOLUTION_DEG:.3g} positions of the head's {RESOLUTION_DEG:.4f} deg "
        "axes (the driver rounds a step to whole positions). One fine level (two for `RULE@2`), "
        "merge rule "
        "`replace`. Built-in scenes as generated; shared meshes placed at "
        f"{MESH_SIZE_M:g} m diagonal, {MESH_DISTANCE_M:g} m ahead (`--place auto`). Every cloud "
        "went through the serial driver on the in-process emulator, scanned as a session scans "
        "by default (continuous serpentine at the top speed, the head's factory acceleration "
        "and base speed), the coarse raster in two passes (`[coarse] two_pass`: every other "
        f"row, then the rows between {SECOND_PASS_WORDS[setup.second_pass]}, and probe "
        "columns at the fine tilt step through the gaps of the first pass's rows, `[coarse] "
        "probe_gaps`, whose shots feed the rule's `hidden_parts` cue; `--one-pass` shoots it "
        "whole, `--no-probes` leaves the columns out) "
        "with its rows shot at the first fine level's pan step where that "
        "divides the coarse one (`[coarse] dense_rows`; the rule and the map read every "
        "fifth column, the coarse grid, and the rule's `thin_parts` cue and its `row_bands` "
        "every shot: `refine_edges`, `refine_curvature` and `gng_curvature` rescan a "
        "silhouette's or a depth step's cells only in a band round the edge as the rows place "
        "it), each "
        "fine level by the time-aware plan of the rule's "
        "poses less those the coarse rows shot "
        "(`selscan.fine_sweeps.sweep_regions`, columns included). `(GNG)`: the session's GNG "
        "map (paper settings, grown to 25 % of the coarse points, then converged); `(NG)`: the "
        "NG baseline map "
        "with as many nodes. `uniform = X`: the uniform raster of the same window whose point "
        "count is nearest X's (whole-position steps, so counts come in quanta of 10-30 %). "
        "Seeds 3-5 of the generated kinds (`--held-out`) were held out of design: no "
        "threshold was chosen on them, except that `wire:3` showed the gap the `thin_parts` "
        "cue closes and its variants were compared there (so `wire:3` is seen, not held out; "
        "the cue has no threshold of its own), and the second pass's `cues` form was compared "
        "on every object here, its one threshold (the crease angle at half the rule's) taken "
        "from the door at a 1.03 deg coarse step; seeds 6-8 were its held-out check. "
        "Completeness and feature completeness at tau = 0.25 % D; FDR = feature density ratio "
        "(1 for uniform sampling). Points are the merged model's (coarse points included); rays "
        "and device seconds are the emulated head's, coarse scan included."
    )


if __name__ == "__main__":
    raise SystemExit(main())
