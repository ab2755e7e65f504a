"""The emulated pan-tilt laser head: the firmware of ``docs/protocol.md``, bytes in, bytes out.

:class:`EmulatedScanner` is sans-I/O: :meth:`~EmulatedScanner.receive` takes the bytes the host
sent and returns the reply units (one ASCII line or one binary frame each) and, while a raster
streams, :meth:`~EmulatedScanner.pump` returns the next row's frames. Every transport (pty,
TCP, the in-process ``scansim://`` handler) drives the same object through
:class:`sim_device.link.DeviceLink`.

The clock
    ``device_seconds`` counts only what the head spends moving and measuring. A move is
    scheduled when commanded (so ``PP`` then ``TP`` overlap, as on a PTU) and completes,
    advancing the clock, as soon as anything observes the axes: a query, a measurement, ``A``,
    a raster. Without ``--realtime`` no wall time passes; with it the transports hold each
    reply for the device time its command took.

It shares only the pure codec (:mod:`drivers.protocol`: grammar, reply lines, frames, CRC) with
the driver; what the head does with a command is decided here.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

from drivers.protocol import (
    ALL_OPS,
    PROTOCOL_VERSION,
    AnyCommand,
    BaudCommand,
    Command,
    CommandError,
    CommandSplitter,
    EndStatus,
    ErrorCode,
    ErrorReply,
    EventAxis,
    EventCode,
    EventFrame,
    Frame,
    Identity,
    LimitEvent,
    MeasurementValue,
    OkReply,
    Progress,
    RasterCommand,
    ReplyFrame,
    encode_frame,
    encode_limit_event,
    encode_reply,
    parse_command,
)
from sim_device.axis import PAN_D46, TILT_D46, Axis, AxisConfig
from sim_device.factory import FACTORY
from sim_device.faults import FaultInjector
from sim_device.raster import RasterJob, ShotSource, Timing, wire_shots


@dataclass(frozen=True)
class DeviceConfig:
    """What kind of head the emulator plays.

    ``scan_extensions=False`` plays a plain PTU: the ``$`` commands are unknown to it (the
    composite driver's pan-tilt); its rangefinder then lives on a port of its own.
    """

    pan: AxisConfig = PAN_D46
    tilt: AxisConfig = TILT_D46
    baud: int = FACTORY.baud
    model: str = "SELSCAN-H1"
    serial: str = "SH1-000001"
    firmware: str = "1.0.0"
    settle_s: float = FACTORY.settle_s
    measure_s: float = FACTORY.measure_s
    homing_s: float = FACTORY.homing_s
    scan_extensions: bool = True
    home_at_power_up: bool = False
    extra_banner: str = field(default="")

    @property
    def banner(self) -> str:
        """The one line the head prints at power-up."""
        kind = "pan-tilt/laser head" if self.scan_extensions else "pan-tilt unit"
        text = f"{self.model} {kind} firmware {self.firmware} protocol {PROTOCOL_VERSION}"
        return f"{text} {self.extra_banner}".rstrip()

    @property
    def version(self) -> str:
        """The ``V`` reply text."""
        return f"selscan head firmware {self.firmware}, PTU dialect, protocol {PROTOCOL_VERSION}"


@dataclass(frozen=True)
class _Settings:
    """What ``DS`` saves, ``DR`` restores, ``DF`` resets and power-up applies.

    Per axis (pan, tilt): speed, acceleration, lower and upper speed bound, base speed; then
    the modes.
    """

    pan: tuple[int, int, int, int, int]
    tilt: tuple[int, int, int, int, int]
    slaved: bool = False
    limits: bool = True
    echo: bool = False
    verbose: bool = False

    @classmethod
    def factory(cls, pan: AxisConfig, tilt: AxisConfig) -> _Settings:
        """The factory (``DF``) settings."""
        return cls(_axis_factory(pan), _axis_factory(tilt))


def _axis_factory(cfg: AxisConfig) -> tuple[int, int, int, int, int]:
    return (cfg.speed, cfg.acceleration, cfg.lower_speed, cfg.upper_speed, cfg.base_speed)


_Handler = Callable[[Command], list[bytes]]


class EmulatedScanner:
    """The head: axes, laser, modes, clock, raster stream, faults. See the module docstring.

    Parameters
    ----------
    rangefinder : ShotSource or None
        The laser's view of the world (a :class:`sim_device.rangefinder.Rangefinder`); None for
        a head without a laser (a plain PTU).
    config : DeviceConfig
        Axes, identity, timing.
    faults : FaultInjector, optional
        Consulted for injected command faults and the power cycle.
    wall_clock : callable, optional
        Wall time in seconds (``time.monotonic``); used only by ``home_at_power_up``, whose
        homing takes ``homing_s`` of real time during which every command gets ``E101``.
    """

    def __init__(
        self,
        rangefinder: ShotSource | None,
        config: DeviceConfig | None = None,
        faults: FaultInjector | None = None,
        wall_clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config or DeviceConfig()
        self.rangefinder = rangefinder
        self.faults = faults or FaultInjector()
        self._wall = wall_clock
        self.pan = Axis(self.config.pan)
        self.tilt = Axis(self.config.tilt)
        self._saved = _Settings.factory(self.config.pan, self.config.tilt)
        self._saved_baud = self.config.baud
        self._scan_id = 0
        self._handlers = self._build_handlers()
        self.power_cycles = 0
        self._boot_output = self._power_up()

    # ------------------------------------------------------------------ public API
    @property
    def baud(self) -> int:
        """The UART's baud rate now."""
        return self._baud

    @property
    def device_seconds(self) -> float:
        """Device clock: motion and measurement time since power-up."""
        return self._now

    @property
    def streaming(self) -> bool:
        """Whether a raster stream has rows left to send."""
        return self._job is not None

    def pose_positions(self) -> tuple[int, int]:
        """Where the axes are now, in positions (settles pending moves)."""
        self._settle()
        return self.pan.position, self.tilt.position

    def take_boot_output(self) -> list[bytes]:
        """The power-up banner, once (the transports send it when they start)."""
        out, self._boot_output = self._boot_output, []
        return out

    def link_lost(self) -> None:
        """The link dropped: a half-received command is lost, the device carries on."""
        self._splitter = CommandSplitter()

    def receive(self, data: bytes) -> list[bytes]:
        """Bytes from the host in, reply units out (echo, replies, events, frames)."""
        out: list[bytes] = []
        start = 0
        for i, byte in enumerate(data):
            if byte in b" \r\n":
                out += self._segment(data[start : i + 1])
                start = i + 1
        if start < len(data):
            out += self._segment(data[start:])
        return out + self._maybe_power_cycle()

    def pump(self) -> list[bytes]:
        """The next row of a running raster (or its END frame)."""
        job = self._job
        if job is None:
            return []
        if self.rangefinder is None:
            return self._end_stream(EndStatus.LASER_FAULT)
        limit = self._row_out_of_reach(job)
        if limit is not None:
            return self._end_limit(job, limit)
        frames, elapsed = job.shoot_row(self._now)
        self._now += elapsed
        out = [encode_frame(f) for f in frames]
        if job.done:
            out += self._end_stream(EndStatus.COMPLETE)
        return out + self._maybe_power_cycle()

    # ------------------------------------------------------------------- plumbing
    def _power_up(self) -> list[bytes]:
        self._now = 0.0
        self._baud = self._saved_baud
        self._laser = False
        self._job: RasterJob | None = None
        self._progress = Progress(0, "IDLE", 0, 0)
        self._splitter = CommandSplitter()
        self.pan.reset()
        self.tilt.reset()
        self._apply(self._saved)
        self._homing_until = 0.0
        if self.config.home_at_power_up:
            # Homing visits the reference switches; the clock counts it once it is done.
            self._homing_until = self._wall() + self.config.homing_s
            self._now = self.config.homing_s
        return [self.config.banner.encode("ascii") + b"\r\n"]

    @property
    def homing(self) -> bool:
        """Whether the head is still homing after power-up (commands get ``E101``)."""
        return self._homing_until > 0.0 and self._wall() < self._homing_until

    def _apply(self, settings: _Settings) -> None:
        for axis, values in ((self.pan, settings.pan), (self.tilt, settings.tilt)):
            axis.speed, axis.acceleration, axis.lower_speed, axis.upper_speed = values[:4]
            axis.base_speed = values[4]
        self._slaved = settings.slaved
        self._limits = settings.limits
        self._echo = settings.echo
        self._verbose = settings.verbose

    def _current(self) -> _Settings:
        def values(axis: Axis) -> tuple[int, int, int, int, int]:
            return (
                axis.speed,
                axis.acceleration,
                axis.lower_speed,
                axis.upper_speed,
                axis.base_speed,
            )

        return _Settings(
            values(self.pan),
            values(self.tilt),
            self._slaved,
            self._limits,
            self._echo,
            self._verbose,
        )

    def _maybe_power_cycle(self) -> list[bytes]:
        # Moves already under way count: the head may die half-way through one.
        horizon = max(self._now, self.pan.end_s(), self.tilt.end_s())
        if not self.faults.power_cycle_due(horizon):
            return []
        self.power_cycles += 1
        return self._power_up()

    def _segment(self, segment: bytes) -> list[bytes]:
        out = [segment] if self._echo and self._job is None else []
        for token in self._splitter.feed(segment):
            out += self._execute(token)
        return out

    def _execute(self, token: bytes | None) -> list[bytes]:
        if token is None:
            return self._error(ErrorCode.LINE_TOO_LONG, "Command too long")
        if any(b < 0x21 or b > 0x7E for b in token):
            # Line noise: answered like any unknown command, the bytes shown escaped.
            shown = "".join(chr(b) if 0x21 <= b <= 0x7E else f"\\x{b:02x}" for b in token)
            return self._error(ErrorCode.UNKNOWN_COMMAND, f"Unknown command '{shown}'")
        try:
            command = parse_command(token)
        except CommandError as err:
            return self._line(err.reply())
        name = _name_of(command)
        if not self.config.scan_extensions and name.startswith("$"):
            return self._error(ErrorCode.UNKNOWN_COMMAND, f"Unknown command {name!r}")
        if self.homing:
            return self._error(ErrorCode.BUSY_HOMING, "Busy homing")
        if self.faults.fails(name):
            persist = isinstance(command, BaudCommand) and command.persist
            return self._injected_fault(name, persist)
        if self._job is not None and name not in ("$RX", "$RQ", "$CK", "H"):
            return self._error(ErrorCode.SCAN_RUNNING, "Scan running")
        try:
            if isinstance(command, RasterCommand):
                return self._start_raster(command)
            if isinstance(command, BaudCommand):
                return self._set_baud(command)
            return self._handlers[command.op](command)
        except CommandError as err:
            return self._line(err.reply())

    def _injected_fault(self, name: str, persist: bool = False) -> list[bytes]:
        if name.startswith(("$L", "$R")):  # the rangefinder failed: the laser goes off
            code, what = ErrorCode.LASER_FAULT, "Laser fault"
        elif name in ("DS", "DR", "DF") or persist:
            code, what = ErrorCode.STORAGE_FAULT, "Settings storage fault"
        else:
            code, what = ErrorCode.AXIS_FAULT, "Axis fault"
        if code is ErrorCode.LASER_FAULT:
            self._laser = False
        return self._error(code, f"{what} (injected) on {name}")

    # ------------------------------------------------------------------- replies
    def _line(self, reply: OkReply | ErrorReply) -> list[bytes]:
        """A reply line, or a REPLY frame while a raster stream is running."""
        job = self._job
        data = encode_reply(reply)
        if job is None:
            return [data]
        text = data.rstrip(b"\r\n").decode("ascii")
        return [encode_frame(ReplyFrame(job.next_seq(), text))]

    def _ok(self, value: object = "", verbose: str = "") -> list[bytes]:
        text = str(value)
        if self._verbose and verbose:
            text = f"{verbose} {text}".strip()
        return self._line(OkReply(text))

    def _error(self, code: ErrorCode, message: str) -> list[bytes]:
        return self._line(ErrorReply(message, int(code)))

    # ------------------------------------------------------------------ the clock
    def _settle(self) -> None:
        """Let pending moves finish: the clock advances to the later axis' arrival."""
        self._now = max(self._now, self.pan.end_s(), self.tilt.end_s())
        self.pan.settle(self._now)
        self.tilt.settle(self._now)

    # ------------------------------------------------------------------ handlers
    def _build_handlers(self) -> dict[str, _Handler]:
        handlers: dict[str, _Handler] = {
            "PP": lambda c: self._position(self.pan, c),
            "TP": lambda c: self._position(self.tilt, c),
            "PO": lambda c: self._offset(self.pan, c),
            "TO": lambda c: self._offset(self.tilt, c),
            "PS": lambda c: self._speed(self.pan, c),
            "TS": lambda c: self._speed(self.tilt, c),
            "PA": lambda c: self._accel(self.pan, c),
            "TA": lambda c: self._accel(self.tilt, c),
            "PB": lambda c: self._base(self.pan, c),
            "TB": lambda c: self._base(self.tilt, c),
            "PU": lambda c: self._bound(self.pan, c, upper=True),
            "TU": lambda c: self._bound(self.tilt, c, upper=True),
            "PL": lambda c: self._bound(self.pan, c, upper=False),
            "TL": lambda c: self._bound(self.tilt, c, upper=False),
            "PR": lambda c: self._ok(f"{self.pan.config.resolution_arcsec:.4f}", "Pan resolution"),
            "TR": lambda c: self._ok(
                f"{self.tilt.config.resolution_arcsec:.4f}", "Tilt resolution"
            ),
            "PN": lambda c: self._ok(self.pan.config.min_pos, "Minimum Pan position is"),
            "PX": lambda c: self._ok(self.pan.config.max_pos, "Maximum Pan position is"),
            "TN": lambda c: self._ok(self.tilt.config.min_pos, "Minimum Tilt position is"),
            "TX": lambda c: self._ok(self.tilt.config.max_pos, "Maximum Tilt position is"),
            "I": self._immediate,
            "S": self._slave,
            "A": self._await,
            "H": self._halt,
            "R": self._reset,
            "V": lambda c: self._ok(self.config.version),
            "F": lambda c: self._ok("FV" if self._verbose else "FT", "Feedback mode is"),
            "FT": lambda c: self._set_flag("_verbose", False),
            "FV": lambda c: self._set_flag("_verbose", True),
            "E": lambda c: self._ok("EE" if self._echo else "ED", "Echo mode is"),
            "EE": lambda c: self._set_flag("_echo", True),
            "ED": lambda c: self._set_flag("_echo", False),
            "L": lambda c: self._ok("LE" if self._limits else "LD", "Limit mode is"),
            "LE": lambda c: self._set_flag("_limits", True),
            "LD": lambda c: self._set_flag("_limits", False),
            "DS": self._save,
            "DR": self._restore,
            "DF": self._factory,
            "$ID": self._identify,
            "$LM": self._measure,
            "$LO": lambda c: self._set_flag("_laser", True),
            "$LF": lambda c: self._set_flag("_laser", False),
            "$LQ": lambda c: self._ok(1 if self._laser else 0, "Laser"),
            "$CK": lambda c: self._clock(),
            "$RX": self._abort,
            "$RQ": lambda c: self._ok(self._progress_now().format(), "Scan progress is"),
        }
        return handlers

    def _set_flag(self, name: str, value: bool) -> list[bytes]:
        setattr(self, name, value)
        return self._ok()

    def _clock(self) -> list[bytes]:
        self._settle()
        return self._ok(f"{self._now:.6f}", "Device seconds")

    # axes -------------------------------------------------------------------
    def _position(self, axis: Axis, c: Command) -> list[bytes]:
        if c.arg is None:
            self._settle()
            return self._ok(axis.position, f"Current {axis.config.name} position is")
        return self._move(axis, c.arg)

    def _offset(self, axis: Axis, c: Command) -> list[bytes]:
        if c.arg is None:
            target = axis.pending if axis.pending is not None else axis.target
            return self._ok(target, f"Target {axis.config.name} position is")
        base = axis.pending if axis.pending is not None else axis.target
        return self._move(axis, base + c.arg)

    def _move(self, axis: Axis, target: int) -> list[bytes]:
        cfg = axis.config
        if self._limits and not cfg.min_pos <= target <= cfg.max_pos:
            bound, word = (
                (cfg.max_pos, "Maximum") if target > cfg.max_pos else (cfg.min_pos, "Minimum")
            )
            raise CommandError(
                ErrorCode.POSITION_OUT_OF_RANGE,
                f"{word} allowable {cfg.name} position is {bound}",
            )
        if self._slaved:
            axis.pending = target
            return self._ok()
        hit = axis.start_move(target, self._now)
        return self._ok() + (self._limit_event(axis) if hit else [])

    def _limit_event(self, axis: Axis) -> list[bytes]:
        letter: Literal["P", "T"] = "P" if axis is self.pan else "T"
        return [encode_limit_event(LimitEvent(letter))]

    def _speed(self, axis: Axis, c: Command) -> list[bytes]:
        name = axis.config.name
        if c.arg is None:
            return self._ok(axis.speed, f"Current {name} speed is")
        if c.arg > axis.upper_speed:
            raise CommandError(
                ErrorCode.SPEED_OUT_OF_RANGE,
                f"Maximum allowable {name} speed is {axis.upper_speed}",
            )
        if c.arg < axis.lower_speed:
            raise CommandError(
                ErrorCode.SPEED_OUT_OF_RANGE,
                f"Minimum allowable {name} speed is {axis.lower_speed}",
            )
        axis.speed = c.arg
        return self._ok()

    def _accel(self, axis: Axis, c: Command) -> list[bytes]:
        name = axis.config.name
        if c.arg is None:
            return self._ok(axis.acceleration, f"Current {name} acceleration is")
        if not 1 <= c.arg <= FACTORY.accel_max_pos_s2:
            raise CommandError(
                ErrorCode.ACCEL_OUT_OF_RANGE,
                f"Allowable {name} acceleration is 1 to {FACTORY.accel_max_pos_s2}",
            )
        axis.acceleration = c.arg
        return self._ok()

    def _base(self, axis: Axis, c: Command) -> list[bytes]:
        """``PB``/``TB``: the base (start-up) speed, 0 .. the upper speed bound."""
        name = axis.config.name
        if c.arg is None:
            return self._ok(axis.base_speed, f"Current {name} base speed is")
        if not 0 <= c.arg <= axis.upper_speed:
            raise CommandError(
                ErrorCode.SPEED_OUT_OF_RANGE,
                f"Allowable {name} base speed is 0 to {axis.upper_speed}",
            )
        axis.base_speed = c.arg
        return self._ok()

    def _bound(self, axis: Axis, c: Command, upper: bool) -> list[bytes]:
        """``PU``/``PL``/``TU``/``TL``: a speed bound in 1..10000, lower <= upper."""
        name, which = axis.config.name, "upper" if upper else "lower"
        if c.arg is None:
            value = axis.upper_speed if upper else axis.lower_speed
            return self._ok(value, f"Current {name} {which} speed bound is")
        if upper:
            lo, hi = max(axis.lower_speed, 1), FACTORY.speed_bound_max_pos_s
        else:
            lo, hi = 1, axis.upper_speed
        if not lo <= c.arg <= hi:
            raise CommandError(
                ErrorCode.SPEED_OUT_OF_RANGE,
                f"Allowable {name} {which} speed bound is {lo} to {hi}",
            )
        if upper:
            axis.upper_speed = c.arg
        else:
            axis.lower_speed = c.arg
        # A speed outside the new bounds is clamped into them.
        axis.speed = min(max(axis.speed, axis.lower_speed), axis.upper_speed)
        axis.base_speed = min(axis.base_speed, axis.upper_speed)
        return self._ok()

    # modes --------------------------------------------------------------------
    def _immediate(self, c: Command) -> list[bytes]:
        self._slaved = False
        return self._ok()

    def _slave(self, c: Command) -> list[bytes]:
        self._slaved = True
        return self._ok()

    def _await(self, c: Command) -> list[bytes]:
        """``A``: start the slaved moves together, and answer when everything stands."""
        events: list[bytes] = []
        for axis in (self.pan, self.tilt):
            if axis.pending is not None:
                if axis.start_move(axis.pending, self._now):
                    events += self._limit_event(axis)
                axis.pending = None
        self._settle()
        return self._ok() + events

    def _halt(self, c: Command) -> list[bytes]:
        for axis in (self.pan, self.tilt):
            axis.halt(self._now)
            axis.pending = None
        if self._job is not None:
            out = self._ok()
            return out + self._end_stream(EndStatus.HALTED)
        return self._ok()

    def _reset(self, c: Command) -> list[bytes]:
        """``R``: home both axes; each touches both end stops (``!T!T!P!P``), then sits at 0."""
        self._settle()
        back = 0.0
        for axis in (self.pan, self.tilt):
            back = max(back, axis.move_s(axis.position))
            axis.pending = None
        self._now += self.config.homing_s + back
        for axis in (self.pan, self.tilt):
            axis.place(0, self._now)
        self._laser = False
        return [b"!T!T!P!P" + encode_reply(OkReply())]

    # settings -----------------------------------------------------------------
    def _save(self, c: Command) -> list[bytes]:
        self._saved = self._current()
        return self._ok()

    def _restore(self, c: Command) -> list[bytes]:
        self._apply(self._saved)
        return self._ok()

    def _factory(self, c: Command) -> list[bytes]:
        """``DF``: factory settings now; the store keeps what ``DS`` saved."""
        self._apply(_Settings.factory(self.config.pan, self.config.tilt))
        return self._ok()

    def _set_baud(self, c: BaudCommand) -> list[bytes]:
        """``@(<baud>,0,F)``: the reply still goes out at the old rate, then the UART switches."""
        if c.persist:
            self._saved_baud = c.baud
        self._baud = c.baud
        return self._ok()

    # laser and scans ----------------------------------------------------------
    def _identify(self, c: Command) -> list[bytes]:
        ident = Identity(
            self.config.model, self.config.serial, self.config.firmware, PROTOCOL_VERSION
        )
        return self._ok(ident.format())

    def _need_laser(self) -> ShotSource:
        if self.rangefinder is None:
            raise CommandError(ErrorCode.LASER_FAULT, "This head has no rangefinder")
        if not self._laser:
            raise CommandError(ErrorCode.LASER_OFF, "Laser is off")
        return self.rangefinder

    def _measure(self, c: Command) -> list[bytes]:
        rangefinder = self._need_laser()
        self._settle()
        shots = rangefinder.measure(
            self.pan.position,
            self.tilt.position,
            self.pan.config.resolution_arcsec,
            self.tilt.config.resolution_arcsec,
        )
        self._now += self.config.measure_s
        ranges, strength, flags = wire_shots(shots)
        value = MeasurementValue(int(ranges[0]), int(strength[0]), int(flags[0]))
        return self._ok(value.format())

    def _start_raster(self, c: RasterCommand) -> list[bytes]:
        rangefinder = self._need_laser()
        for axis, lo, hi in (
            (self.pan, c.pan_start, c.pan_start + (c.cols - 1) * c.pan_step),
            (self.tilt, c.tilt_start, c.tilt_start + (c.rows - 1) * c.tilt_step),
        ):
            if self._limits and (lo < axis.config.min_pos or hi > axis.config.max_pos):
                raise CommandError(
                    ErrorCode.POSITION_OUT_OF_RANGE,
                    f"Raster {axis.config.name} {lo}..{hi} exceeds limits "
                    f"{axis.config.min_pos}..{axis.config.max_pos}",
                )
        self._settle()
        self._scan_id = (self._scan_id % 0xFFFF) + 1
        timing = Timing(self.config.settle_s, self.config.measure_s)
        ack = self._ok(f"{self._scan_id},{c.rows},{c.cols}")
        self._job = RasterJob(c, self._scan_id, rangefinder, self.pan, self.tilt, timing)
        self._progress = Progress(self._scan_id, "RUNNING", c.start_row, c.lines)
        return ack

    def _row_out_of_reach(self, job: RasterJob) -> Axis | None:
        """The axis whose end stop the next line would run into (limits disabled)."""
        fixed, swept, _, _ = job.row_positions(job.next_row)
        fixed_axis, swept_axis = (
            (self.pan, self.tilt) if job.command.by_columns else (self.tilt, self.pan)
        )
        if not fixed_axis.config.hard_min <= fixed <= fixed_axis.config.hard_max:
            return fixed_axis
        lo, hi = int(swept.min()), int(swept.max())
        if lo < swept_axis.config.hard_min or hi > swept_axis.config.hard_max:
            return swept_axis
        return None

    def _end_limit(self, job: RasterJob, axis: Axis) -> list[bytes]:
        code = EventAxis.PAN if axis is self.pan else EventAxis.TILT
        stop = axis.config.hard_max if axis.target >= 0 else axis.config.hard_min
        event: Frame = EventFrame(
            job.next_seq(), job.scan_id, int(EventCode.LIMIT), int(code), stop
        )
        return [encode_frame(event), *self._end_stream(EndStatus.LIMIT)]

    def _end_stream(self, status: EndStatus) -> list[bytes]:
        job = self._job
        if job is None:
            return []
        state = {
            EndStatus.COMPLETE: "COMPLETE",
            EndStatus.ABORTED: "ABORTED",
            EndStatus.HALTED: "HALTED",
            EndStatus.LIMIT: "LIMIT",
            EndStatus.LASER_FAULT: "LASER_FAULT",
        }[status]
        frame = job.end_frame(status)
        self._job = None
        self._progress = Progress(job.scan_id, state, job.next_row, job.command.lines)
        return [encode_frame(frame)]

    def _abort(self, c: Command) -> list[bytes]:
        """``$RX``: stop the stream: REPLY ``*``, then END (ABORTED); harmless when idle."""
        return self._ok() + self._end_stream(EndStatus.ABORTED)

    def _progress_now(self) -> Progress:
        job = self._job
        if job is None:
            return self._progress
        return Progress(job.scan_id, "RUNNING", job.next_row, job.command.lines)


FAULTABLE_COMMANDS = frozenset(ALL_OPS | {"$RS", "@"})
"""Names ``--fail-command`` accepts: every command of the protocol (``@`` is the baud command)."""


def _name_of(command: AnyCommand) -> str:
    if isinstance(command, RasterCommand):
        return "$RS"
    if isinstance(command, BaudCommand):
        return "@"
    return command.op
