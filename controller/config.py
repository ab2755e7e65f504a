"""The session configuration: pydantic models, TOML loading, CLI overrides, the example.

Every section forbids unknown keys, so a typo is an error naming the key rather than a setting
silently ignored. Checks that need the device (the coarse window against its travel limits) run
in :func:`check_against_device`, after identification and before the first move; it also snaps
the steps and the coarse window to the head's positions (the values here stay as given).
"""

from __future__ import annotations

import contextlib
import json
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from controller.errors import ConfigError
from drivers.interface import CONTINUOUS, STOP_AND_SHOOT, DeviceInfo, ScanSettings
from drivers.registry import check_driver_name, is_import_path, load_factory
from selscan.device_grid import SessionGrid, session_grid
from selscan.gng import GNGParams
from selscan.normalize import Normalization
from selscan.selection import available_strategies, make_strategy

PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
_FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
OptionValue = str | int | _FiniteFloat | bool | list[str | int | _FiniteFloat | bool]
# What a strictly typed key wants, in TOML's words, for the message on a value of another type.
_TOML_TYPE = {
    "float_type": "a number",
    "int_type": "an integer",
    "bool_type": "true or false",
    "string_type": "a quoted string",
}


class _Section(BaseModel):
    # strict: `step_deg = true` or `step_deg = "1.0"` is a mistake to name, not a value to coerce
    # (an int is still a float, as TOML writes `step_deg = 1`).
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class DriverConfig(_Section):
    """Which driver talks to the head, where, and with what options.

    ``name`` is an installed driver (the ``selscan.drivers`` entry points). A
    ``package.module:Class`` import path runs code that the config names, so it needs
    ``allow_import_path = true``: the operator's statement that the config is trusted.
    """

    name: str = "serial"
    url: str | None = None
    options: dict[str, OptionValue] = Field(default_factory=dict)
    allow_import_path: bool = False

    @model_validator(mode="after")
    def _known_driver(self) -> DriverConfig:
        check_driver_name(self.name, allow_import_path=self.allow_import_path)
        if is_import_path(self.name):  # allowed: check it names a driver class, call nothing
            load_factory(self.name, allow_import_path=True)
        return self


class CoarseConfig(_Section):
    """The coarse window (degrees, inclusive) and its raster step."""

    # TOML and JSON give arrays: the pair may be a list, its numbers stay strict
    pan_deg: Annotated[tuple[float, float], Field(strict=False)] = (-20.0, 20.0)
    tilt_deg: Annotated[tuple[float, float], Field(strict=False)] = (-15.0, 15.0)
    step_deg: PositiveFloat = 1.0
    #: Shoot the coarse rows at the first fine level's pan step when the coarse stage scans
    #: continuously and that costs no head time (:mod:`controller.coarse_rows`).
    dense_rows: bool = True
    #: Shoot every other coarse row first, then the rows between only where they are wanted
    #: (:mod:`controller.coarse_passes`).
    two_pass: bool = True
    #: Where the second pass shoots the rows between: ``"cues"``, only across the columns where
    #: the first pass's rows show an edge, a crease, a thin part or a gap, read with the ROI
    #: rule's thresholds (:mod:`selscan.fill_cues`; an edge rule's: with a curvature or map
    #: rule it shoots them as ``"returns"`` does); ``"returns"``, across every column where
    #: they returned (:func:`selscan.coarse_fill.fill_rows`).
    second_pass: Literal["cues", "returns"] = "cues"
    #: With two passes, also sweep probe columns through the gaps of the first pass's rows,
    #: for parts that lie wholly between two rows (:mod:`selscan.gap_probes`).
    probe_gaps: bool = True

    @field_validator("pan_deg", "tilt_deg")
    @classmethod
    def _ordered(cls, value: tuple[float, float], info: Any) -> tuple[float, float]:
        lo, hi = value
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ValueError("the window bounds must be finite numbers")
        if lo > hi:
            raise ValueError(f"min {lo} is above max {hi}: write it as [min, max]")
        limit = 180.0 if info.field_name == "pan_deg" else 90.0
        if lo < -limit or hi > limit:
            raise ValueError(f"must lie within [-{limit:g}, {limit:g}] degrees")
        return value


_GNG_DEFAULTS = GNGParams()


class GNGConfig(_Section):
    """GNG parameters and the stopping rule; defaults from :class:`selscan.gng.GNGParams`.

    One source of defaults, so a session and ``selscan model`` grow the same map on the same
    cloud (a session then lets it converge, ``selscan model`` with ``--adapt-epochs``).
    Provenance, stated as it is: the paper (Cretu, Petriu, Payeur 2008) gives only lambda = 3
    and a_max = 20. eps_b = 0.2, eps_n = 0.006, alpha = 0.5 and d = 0.995 are the
    library's defaults: ``notes/gng.md`` records eps_b and eps_n as MDP's
    ``GrowingNeuralGasNode`` defaults, and :mod:`selscan.gng` attributes the set to Fritzke
    (1995); they are not the paper's. The earlier prototype (``notes/selection.md``) used
    eps_b = 0.05, eps_n = 0.0006 under the label "paper settings", which the paper does not give.

    The size cap (``max_nodes_fraction``, ``max_nodes``) and ``max_epochs`` are the session's
    own: the library's default (one pass) suits a single cloud, a session wants a bound.
    ``target_error`` is in the cloud's own units (metres), as ``selscan model --target-error``:
    :meth:`params` converts it with the cloud's normalisation before training.

    ``adapt_epochs`` and ``adapt_plateau`` let the map converge once growth stops (the size
    cap stops it before one pass ends, with the nodes still in the chains growth left): at
    most ``adapt_epochs`` whole passes of adaptation without insertion, ending early once a
    pass lowers the mean quantisation error by less than ``adapt_plateau`` (relative).
    ``adapt_epochs = 0`` is the paper's form, the grown map as it is
    (:func:`selscan.gng.train_converged_gng`).
    """

    eps_b: float = Field(default=_GNG_DEFAULTS.eps_b, gt=0, le=1)
    eps_n: float = Field(default=_GNG_DEFAULTS.eps_n, ge=0, le=1)
    lam: int = Field(default=_GNG_DEFAULTS.lam, ge=1)
    a_max: int = Field(default=_GNG_DEFAULTS.a_max, ge=0)
    alpha: float = Field(default=_GNG_DEFAULTS.alpha, gt=0, le=1)
    d: float = Field(default=_GNG_DEFAULTS.d, gt=0, le=1)
    max_nodes_fraction: float | None = Field(default=0.25, gt=0, le=1)
    max_nodes: int | None = Field(default=None, ge=3)
    target_error: PositiveFloat | None = None
    max_epochs: int | None = Field(default=20, ge=1)
    adapt_epochs: int = Field(default=10, ge=0)
    adapt_plateau: float = Field(default=0.01, ge=0, lt=1, allow_inf_nan=False)

    def params(self, n_points: int, normalization: Normalization | None = None) -> GNGParams:
        """The :class:`GNGParams` for a cloud of ``n_points`` (the size rule made absolute).

        ``normalization`` is the one the cloud is trained in: ``target_error`` (metres) becomes
        normalised units with it. Without one (validation only) it is passed on unconverted.
        """
        caps = [c for c in (self.max_nodes,) if c is not None]
        if self.max_nodes_fraction is not None:
            caps.append(max(3, math.ceil(self.max_nodes_fraction * n_points)))
        target = self.target_error
        if target is not None and normalization is not None:
            target = float(normalization.unscale_length(target))
        return GNGParams(
            eps_b=self.eps_b,
            eps_n=self.eps_n,
            lam=self.lam,
            a_max=self.a_max,
            alpha=self.alpha,
            d=self.d,
            max_nodes=min(caps) if caps else None,
            target_error=target,
            max_epochs=self.max_epochs,
        )

    @model_validator(mode="after")
    def _has_stop(self) -> GNGConfig:
        if self.max_nodes is None and self.max_nodes_fraction is None and not self.target_error:
            if self.max_epochs is None:
                raise ValueError(
                    "gng needs a stopping rule: set max_nodes, max_nodes_fraction, "
                    "target_error or max_epochs"
                )
        self.params(1000)  # the library's own checks, with its messages
        return self


class RoiConfig(_Section):
    """How regions are chosen and how much border their windows get."""

    strategy: str = "refine_edges"
    options: dict[str, OptionValue] = Field(default_factory=dict)
    # Unset, a session makes it half its coarse step (SessionConfig); 0.5 is half the default.
    margin_deg: float = Field(default=0.5, ge=0, allow_inf_nan=False)
    min_window_points: int = Field(default=4, ge=1)

    @field_validator("strategy")
    @classmethod
    def _known(cls, value: str) -> str:
        if value not in available_strategies():
            raise ValueError(
                f"unknown ROI strategy {value!r}; available: {', '.join(available_strategies())}"
            )
        return value

    @model_validator(mode="after")
    def _options_fit(self) -> RoiConfig:
        make_strategy(self.strategy, dict(self.options))  # its ValueError names the option
        return self


class FineConfig(_Section):
    """Fine rescans: the first level's step, how much finer each further level is, and who
    shapes the windows.

    ``planner = "time_aware"`` scans the poses the strategy wants by the windows the
    device-time model finds fastest on the identified head (rows merged across gaps, bands
    swept as one row: :mod:`selscan.fine_sweeps`); ``"strategy"`` scans the strategy's own
    windows, as sessions did before. ``columns``: the time-aware plan may sweep poses along
    tilt-running edges by columns where the model says it pays, on a head that scans by
    columns (:attr:`drivers.interface.DeviceInfo.scans_columns`).
    """

    step_deg: PositiveFloat = 0.25
    level_step_ratio: float = Field(default=0.5, gt=0, lt=1)
    planner: Literal["time_aware", "strategy"] = "time_aware"
    columns: bool = True

    def step_of_level(self, level: int) -> float:
        """Raster step of fine level ``level`` (1-based)."""
        return self.step_deg * self.level_step_ratio ** (level - 1)


ScanModeName = Literal["continuous", "stop_and_shoot"]
ScanStage = Literal["coarse", "fine"]


class ScanLevelConfig(_Section):
    """How one stage's rasters run; every key unset takes the ``[scan]`` value, then the head's.

    ``mode``: continuous sweeps (shots triggered by position as the pan passes them) or
    stop-and-shoot. ``serpentine``: odd rows run backwards. ``sweep_speed_deg_s`` and
    ``accel_deg_s2`` are set on both axes, within the bounds the head reports.
    """

    mode: ScanModeName | None = None
    serpentine: bool | None = None
    sweep_speed_deg_s: PositiveFloat | None = None
    accel_deg_s2: PositiveFloat | None = None


class ScanConfig(ScanLevelConfig):
    """The ``[scan]`` table; ``[scan.coarse]`` and ``[scan.fine]`` override it per stage.

    Defaults, resolved against the identified head (:func:`scan_settings`): continuous where
    the head supports it, else stop-and-shoot; serpentine when continuous; the fastest speed
    both axes allow (``PU``/``TU``); the pan acceleration the head reported at connect.
    """

    coarse: ScanLevelConfig = ScanLevelConfig()
    fine: ScanLevelConfig = ScanLevelConfig()

    def stage(self, stage: ScanStage) -> ScanLevelConfig:
        """The stage's own keys over the table's."""
        own = getattr(self, stage).model_dump(exclude_none=True)
        base = ScanLevelConfig.model_validate(
            self.model_dump(exclude={"coarse", "fine"}, exclude_none=True)
        )
        return base.model_copy(update=own)


class BudgetConfig(_Section):
    """Limits on the whole session (coarse scan included); None for no limit.

    ``device_seconds`` refuses a stage whose estimate (:mod:`selscan.device_time`) exceeds what
    is left. ``confirm_long_coarse`` lets a coarse stage estimated over
    :data:`LONG_COARSE_S` (4 device hours) run (``selscan run --yes``).
    """

    points: int | None = Field(default=None, ge=1)
    device_seconds: PositiveFloat | None = None
    confirm_long_coarse: bool = False


LONG_COARSE_S = 4 * 3600.0
"""A coarse stage estimated longer than this runs only when confirmed (``--yes``)."""


class RetryConfig(_Section):
    """Automatic retry of recoverable device faults."""

    max_attempts: int = Field(default=3, ge=1, le=100)
    backoff_s: float = Field(default=0.2, ge=0, le=60)


class OutputConfig(_Section):
    """Where the session directory goes (None: ``selscan-<time>`` in the working directory)."""

    dir: str | None = None


class MergeConfig(_Section):
    """What happens to lower-level points inside rescanned windows (see selscan.merge)."""

    rule: Literal["replace", "keep"] = "replace"


class SessionConfig(_Section):
    """A whole selective scanning session."""

    seed: int = Field(default=0, ge=0)
    levels: int = Field(default=1, ge=1, le=5)
    driver: DriverConfig = DriverConfig()
    coarse: CoarseConfig = CoarseConfig()
    gng: GNGConfig = GNGConfig()
    roi: RoiConfig = RoiConfig()
    fine: FineConfig = FineConfig()
    scan: ScanConfig = ScanConfig()
    budget: BudgetConfig = BudgetConfig()
    retry: RetryConfig = RetryConfig()
    merge: MergeConfig = MergeConfig()
    output: OutputConfig = OutputConfig()

    @model_validator(mode="before")
    @classmethod
    def _margin_half_the_coarse_step(cls, data: Any) -> Any:
        """Default ``roi.margin_deg`` to half ``coarse.step_deg``, as the benchmark's margin.

        A fixed 0.5 deg was half a step only at the default 1 deg; at 0.51 deg it was a whole
        step (issue 12). Values of the wrong type are left for the field checks to name.
        """
        if not isinstance(data, dict):
            return data
        roi, coarse = data.get("roi", {}), data.get("coarse", {})
        if not isinstance(roi, dict) or not isinstance(coarse, dict) or "margin_deg" in roi:
            return data
        step = coarse.get("step_deg", CoarseConfig().step_deg)
        if isinstance(step, bool) or not isinstance(step, int | float) or not step > 0:
            return data
        return {**data, "roi": {**roi, "margin_deg": step / 2}}

    @model_validator(mode="after")
    def _fine_finer_than_coarse(self) -> SessionConfig:
        if not self.fine.step_deg < self.coarse.step_deg:
            raise ValueError(
                f"fine.step_deg ({self.fine.step_deg:g}) must be smaller than coarse.step_deg "
                f"({self.coarse.step_deg:g})"
            )
        n = coarse_points(self)
        if self.budget.points is not None and self.budget.points < n:
            raise ValueError(
                f"budget.points ({self.budget.points}) is below the coarse scan's {n} points: "
                "raise the budget or use a larger coarse step"
            )
        return self


def coarse_points(config: SessionConfig) -> int:
    """Rays of the coarse raster."""
    from selscan.windows import ScanWindow

    c = config.coarse
    return ScanWindow.square(c.pan_deg, c.tilt_deg, c.step_deg).n_points


def _format_errors(err: ValidationError, source: str) -> str:
    lines: list[str] = []
    for e in err.errors():
        loc = [str(p) for p in e["loc"] if not isinstance(p, int)]
        if loc[1:2] == ["options"] and len(loc) > 3:  # one line for a value no union member took
            line = f"{'.'.join(loc[:3])} must be a string, an integer, a finite number, true, "
            line += "false or a list of them"
        elif e["type"] == "extra_forbidden":
            line = f"unknown key '{'.'.join(loc)}': remove it or check its spelling"
        elif e["type"] in _TOML_TYPE and loc[1:2] != ["options"]:
            line = _wrong_type(".".join(loc), e["type"], e["input"])
        else:
            msg = str(e["msg"]).removeprefix("Value error, ")
            line = f"{'.'.join(loc)}: {msg}" if loc else msg
        if line not in lines:
            lines.append(line)
    return f"{source}: invalid configuration: " + "; ".join(lines)


def _wrong_type(key: str, kind: str, given: object) -> str:
    """``step_deg = "1.0"`` named as such: strict types coerce nothing."""
    line = f"{key} must be {_TOML_TYPE[kind]}, not {json.dumps(given, default=str)}"
    if isinstance(given, str) and kind != "string_type":
        unquoted = given.strip().lower() in ("true", "false")
        with contextlib.suppress(ValueError):
            unquoted = unquoted or math.isfinite(float(given))
        if unquoted:
            line += "; write it without quotes"
    return line


def validate_config(data: Mapping[str, Any], source: str = "configuration") -> SessionConfig:
    """Validate a plain mapping (parsed TOML, a manifest's copy) into a config.

    Raises
    ------
    ConfigError
        Naming every bad or unknown key.
    """
    try:
        return SessionConfig.model_validate(dict(data))
    except ValidationError as err:
        raise ConfigError(_format_errors(err, source)) from err


def load_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file into a mapping.

    Raises
    ------
    ConfigError
        For a missing, unreadable or malformed file.
    """
    p = Path(path)
    try:
        with p.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError as err:
        raise ConfigError(f"{p}: config file not found") from err
    except OSError as err:
        raise ConfigError(f"{p}: cannot read the config file: {err.strerror}") from err
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{p}: not valid TOML: {err}") from err
    except UnicodeDecodeError as err:
        raise ConfigError(
            f"{p}: not a text file in UTF-8 (byte {err.start}): save it as UTF-8 TOML"
        ) from err


def apply_overrides(data: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of ``data`` with dotted keys (``coarse.step_deg``) set; None values are skipped."""
    result: dict[str, Any] = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
    for dotted, value in overrides.items():
        if value is None:
            continue
        *parents, leaf = dotted.split(".")
        node = result
        for key in parents:
            child = node.get(key)
            node[key] = dict(child) if isinstance(child, dict) else {}
            node = node[key]
        node[leaf] = value
    return result


def load_config(
    path: str | Path | None = None, overrides: Mapping[str, Any] | None = None
) -> SessionConfig:
    """Load a session from TOML (or defaults), apply CLI overrides and validate it.

    Raises
    ------
    ConfigError
    """
    data = load_toml(path) if path is not None else {}
    source = str(path) if path is not None else "configuration"
    return validate_config(apply_overrides(data, overrides or {}), source)


def check_against_device(config: SessionConfig, info: DeviceInfo) -> SessionGrid:
    """Check the session against the identified device and snap it to its positions.

    Runs before the first move. The config stays as the operator gave it; the returned grid
    holds what the head will really scan (see :mod:`selscan.device_grid`): every step a whole
    number of positions, the coarse window on positions. That snap is never an error by
    itself (a step moved by more than 5 % gets a note in the event log, see
    :func:`selscan.device_grid.step_notes`); two steps that become the same number of
    positions are, since a level would not be finer than the one before.

    Raises
    ------
    ConfigError
        Naming the axis, the window and the device's limits, or the steps that collapse.
    """
    c = config.coarse
    for axis, (lo, hi), limits in (("pan", c.pan_deg, info.pan), ("tilt", c.tilt_deg, info.tilt)):
        if not (limits.contains(lo) and limits.contains(hi)):
            raise ConfigError(
                f"coarse.{axis}_deg [{lo:g}, {hi:g}] is outside the travel limits of "
                f"{info.model} ({axis} {limits.min_deg:g} .. {limits.max_deg:g} deg): "
                "shrink the window"
            )
    finest = config.fine.step_of_level(config.levels)
    for axis, limits in (("pan", info.pan), ("tilt", info.tilt)):
        if finest < 0.999 * limits.resolution_deg:
            raise ConfigError(
                f"the finest step ({finest:g} deg at level {config.levels}) is below the {axis} "
                f"resolution of {info.model} ({limits.resolution_deg:g} deg): use a coarser "
                "fine.step_deg or fewer levels"
            )
    for stage in ("coarse", "fine"):
        scan_settings(config.scan.stage(stage), info, driver_mode_option(config), f"scan.{stage}")
    try:
        return session_grid(
            c.pan_deg,
            c.tilt_deg,
            c.step_deg,
            fine_steps(config),
            info.pan.resolution_deg,
            info.tilt.resolution_deg,
        )
    except ValueError as err:
        raise ConfigError(f"coarse.step_deg, fine.step_deg on {info.model}: {err}") from err


def driver_mode_option(config: SessionConfig) -> int | None:
    """The serial driver's ``mode`` option (``$RS`` mode bits), if the config sets it."""
    mode = config.driver.options.get("mode")
    if isinstance(mode, int) and not isinstance(mode, bool):
        return mode
    return None


def scan_settings(
    scan: ScanLevelConfig, info: DeviceInfo, driver_mode: int | None = None, key: str = "scan"
) -> ScanSettings:
    """A stage's scan settings on the identified head, defaults filled in and checked.

    ``driver_mode`` (the driver option ``mode``'s bits) stands in for an unset ``mode`` and
    ``serpentine``: a config written before ``[scan]`` keeps the mode it chose.

    Raises
    ------
    ConfigError
        Naming ``key``, the value and the head's bound it breaks, or the mode it lacks.
    """
    mode: str
    if scan.mode is not None:
        mode = scan.mode
    elif driver_mode is not None:
        mode = CONTINUOUS if driver_mode & 1 else STOP_AND_SHOOT
    else:
        mode = CONTINUOUS if info.supports_continuous else STOP_AND_SHOOT
    if mode not in info.scan_modes:
        raise ConfigError(
            f"{key}.mode = {mode!r}, but {info.model} scans {' or '.join(info.scan_modes)} "
            'only: set [scan] mode = "stop_and_shoot" (or leave it unset)'
        )
    if scan.serpentine is not None:
        serpentine = scan.serpentine
    elif driver_mode is not None:
        serpentine = bool(driver_mode & 2)
    else:
        serpentine = mode == CONTINUOUS
    bounds = info.motion_bounds
    speed, accel = scan.sweep_speed_deg_s, scan.accel_deg_s2
    if bounds is None:
        if speed is not None or accel is not None:
            raise ConfigError(
                f"{key}: {info.model} reports no speed or acceleration bounds, so selscan "
                "cannot set them: remove sweep_speed_deg_s and accel_deg_s2"
            )
        return ScanSettings(mode, serpentine)
    top, most = bounds.top_speed_deg_s, bounds.max_accel_deg_s2
    slowest = max(bounds.pan.min_speed_deg_s, bounds.tilt.min_speed_deg_s)
    if speed is None:
        speed = top
    elif not slowest * 0.999 <= speed <= top * 1.001:
        raise ConfigError(
            f"{key}.sweep_speed_deg_s = {speed:g} is outside what {info.model} allows "
            f"({slowest:.4g} .. {top:.4g} deg/s, its speed bounds {bounds.pan.speed_names[0]}"
            f"..{bounds.pan.speed_names[1]}): choose a speed in that range or leave it unset "
            "(the fastest)"
        )
    if accel is None:
        timing = info.timing
        accel = None if timing is None else timing.pan.accel_pos_s2 * timing.pan.deg_per_pos
    elif accel > most * 1.001:
        raise ConfigError(
            f"{key}.accel_deg_s2 = {accel:g} is above the acceleration bound of {info.model} "
            f"({most:.5g} deg/s^2): lower it, or leave it unset for the head's own (README, "
            '"Scan modes", on what a loaded head holds)'
        )
    return ScanSettings(mode, serpentine, speed, accel)


def fine_steps(config: SessionConfig) -> list[float]:
    """The configured (nominal) step of every fine level, level 1 first."""
    return [config.fine.step_of_level(level) for level in range(1, config.levels + 1)]


EXAMPLE_TOML = """\
# selscan session configuration. Every key is optional; unknown keys are errors.
# Angles are degrees, lengths metres. Command-line flags of `selscan run` override these.

seed = 0      # seeds GNG training (and so the whole session): same seed, same model
levels = 1    # fine rescans: 2 rescans each region's own regions once more, finer

[driver]
name = "serial"              # a driver registered under the `selscan.drivers` entry points
# allow_import_path = true   # let name be "package.module:Class": runs code the config
#                            # names, so set it only for a config you trust
url = "/dev/ttyUSB0"         # any pyserial URL: /dev/ttyUSB0, socket://127.0.0.1:7777, ...
# options = { baudrate = 115200 }   # passed to the driver

[coarse]
pan_deg = [-20.0, 20.0]      # inclusive window, checked against the device's limits
tilt_deg = [-15.0, 15.0]
step_deg = 1.0               # snapped to whole head positions: 0.977 deg (19) on a PTU-D46
dense_rows = true            # continuous: shoot the rows at the fine pan step when it is free
#                            # (a fine step whose positions divide the coarse step's)
two_pass = true              # every other row first, then the rows between only where wanted:
second_pass = "cues"         # where the first pass's rows show an edge, crease, thin part or
#                            # gap (plus one coarse step each side), read with the [roi] edge
#                            # rule's thresholds; "returns": wherever the first pass returned
#                            # (what a curvature or map rule, e.g. paper, always gets)
probe_gaps = true            # with two passes: a column through each gap of the first pass's
#                            # rows, for parts lying wholly between two rows (a rung, a wire)

[gng]                        # defaults of selscan.gng.GNGParams, as `selscan model` uses
lam = 3                      # the paper's (Cretu, Petriu, Payeur 2008): signals per insertion
a_max = 20                   # the paper's: maximum edge age
eps_b = 0.2                  # not in the paper: the library's (MDP's) winner step
eps_n = 0.006                # ... and neighbour step
alpha = 0.5                  # error factor at an insertion
d = 0.995                    # error factor per signal
max_nodes_fraction = 0.25    # stop growing at this share of the coarse points ...
# max_nodes = 500            # ... or at this many nodes (the smaller cap wins)
# target_error = 0.002       # ... or at this mean quantisation error, in metres (cloud units)
max_epochs = 20              # safety bound on passes over the cloud
adapt_epochs = 10            # then adapt without insertion for at most this many passes
#                            # (0: the paper's form, the grown map as it is, which `selscan
#                            # model` trains unless given --adapt-epochs) ...
adapt_plateau = 0.01         # ... ending once a pass lowers the quantisation error by less
#                            # than this share

[roi]
strategy = "refine_edges"    # ROI rule: refine_edges (default), range_edges, gng_edges, paper
options = { jump_factor = 3.0, crease_deg = 35.0 }   # per rule; docs/architecture.md lists them
# strategy = "paper"; options = { factor = 1.0, min_nodes = 3 }
# margin_deg = 0.5           # border added around every selected cell; default half of
#                            # coarse.step_deg (0.5 at 1.0 deg)
min_window_points = 4        # smaller windows are skipped

[fine]
step_deg = 0.25              # must be smaller than coarse.step_deg
level_step_ratio = 0.5       # each further level's step = previous step x this
# planner = "time_aware"     # scan the wanted poses by the windows the device-time model
#                            # finds fastest on this head; "strategy": the rule's own windows
# columns = true             # the time-aware plan may sweep tilt-running edges by columns
#                            # (on a head that scans by columns: the selscan head)

[scan]                       # how rasters run; every key defaults to what the head allows
# mode = "continuous"        # default: continuous where the head supports it (the selscan
#                            # head), else "stop_and_shoot" (the composite PTU + LW20)
# serpentine = true          # odd rows run backwards; default: true when continuous
# sweep_speed_deg_s = 149.1  # both axes; default: the fastest the head allows (PU/TU,
#                            # 2900 positions/s = 149.1 deg/s on a PTU-D46)
# accel_deg_s2 = 102.9       # both axes; default: the head's as read at connect (factory
#                            # 2000 positions/s^2 = 102.9 deg/s^2). Up to the bound the head
#                            # accepts (5143 deg/s^2), but a stepper that is asked for more
#                            # than its load allows loses steps without a word, and no maker's
#                            # figure for a loaded PTU-D46 is known: keep the factory value
#                            # unless you have checked yours (README, "Scan modes")
# [scan.coarse]              # overrides for the coarse raster, same keys
# [scan.fine]                # overrides for every fine level, same keys
# accel_deg_s2 = 300.0

[budget]                     # whole-session limits; most valuable regions are planned first
# points = 200000
# device_seconds = 1800.0    # a stage whose estimate exceeds what is left is refused
# confirm_long_coarse = true # run a coarse stage estimated over 4 device hours (--yes)

[retry]
max_attempts = 3             # tries of one operation on a recoverable device fault
backoff_s = 0.2

[merge]
rule = "replace"             # or "keep": coarse points inside rescanned windows

[output]
# dir = "sessions/door-01"   # default: selscan-<date>-<time> in the working directory
"""
