"""Deterministic fault injection between the emulated head and its link.

Each fault is off unless its option asks for it, and every random choice comes from its own
generator seeded from ``seed``, so switching one fault on does not change what another does and
the same seed replays the same faults:

- ``corrupt_p``: each byte the device sends is garbled (XOR with a non-zero byte) with
  probability P;
- ``drop_p``: each reply line or binary frame is dropped whole with probability P;
- ``delay_ms``: every reply waits this long before it goes out;
- ``link_drop_after_bytes``: the n-th connection drops after that many bytes sent (one entry
  per connection; later connections never drop); the process keeps serving;
- ``fail_commands``: the device answers a chosen command with a fault reply, its first N times
  (or every time);
- ``power_cycle_after_s``: once the device clock passes S seconds the head power-cycles: the
  banner again and every setting back to its power-up value.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

ALWAYS = math.inf
"""``fail_commands`` count meaning "every time"."""

_STREAM_CORRUPT, _STREAM_DROP = 1, 2


@dataclass(frozen=True)
class FaultConfig:
    """Which faults are on; the default injects none."""

    seed: int = 0
    corrupt_p: float = 0.0
    drop_p: float = 0.0
    delay_ms: float = 0.0
    link_drop_after_bytes: tuple[int, ...] = ()
    fail_commands: dict[str, float] = field(default_factory=dict)
    power_cycle_after_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("corrupt_p", "drop_p"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {value}")
        if self.delay_ms < 0:
            raise ValueError(f"delay_ms must not be negative, got {self.delay_ms}")
        if any(n < 0 for n in self.link_drop_after_bytes):
            raise ValueError(
                f"link_drop_after_bytes must be >= 0, got {self.link_drop_after_bytes}"
            )
        if self.power_cycle_after_s is not None and not self.power_cycle_after_s > 0:
            raise ValueError(f"power_cycle_after_s must be > 0, got {self.power_cycle_after_s}")

    @property
    def any_link_fault(self) -> bool:
        """Whether any fault acts on the bytes on the link."""
        return bool(self.corrupt_p or self.drop_p or self.delay_ms or self.link_drop_after_bytes)


def parse_fail_command(spec: str) -> tuple[str, float]:
    """``CMD[:N]`` -> (normalised command name, count); no ``:N`` means every time.

    Raises
    ------
    ValueError
        If the count is not a positive integer or the name is empty.
    """
    name, sep, count_text = spec.partition(":")
    name = name.strip().upper()
    if not name:
        raise ValueError(f"--fail-command {spec!r}: give a command name such as PP or $LM")
    if not sep:
        return name, ALWAYS
    try:
        count = int(count_text)
    except ValueError:
        raise ValueError(
            f"--fail-command {spec!r}: N must be an integer, got {count_text!r}"
        ) from None
    if count < 1:
        raise ValueError(f"--fail-command {spec!r}: N must be at least 1")
    return name, float(count)


def check_command_names(names: Iterable[str], known: Iterable[str]) -> None:
    """Reject ``--fail-command`` names the head does not know (a typo would never fire).

    Raises
    ------
    ValueError
        Naming the unknown command and, when it differs only by the ``$`` prefix, the fix.
    """
    known_set = {k.upper() for k in known}
    for name in names:
        if name in known_set:
            continue
        hint = f"; did you mean ${name}?" if f"${name}" in known_set else ""
        raise ValueError(
            f"--fail-command {name}: not a command of the head{hint} (known: "
            f"{', '.join(sorted(known_set))})"
        )


def parse_byte_counts(values: Iterable[str]) -> tuple[int, ...]:
    """Repeated or comma-separated ``--link-drop-after-bytes`` values -> byte counts."""
    counts: list[int] = []
    for value in values:
        for part in value.split(","):
            part = part.strip()
            if not part:
                continue
            try:
                counts.append(int(part))
            except ValueError:
                raise ValueError(
                    f"--link-drop-after-bytes: {part!r} is not a whole number of bytes"
                ) from None
    return tuple(counts)


class FaultInjector:
    """Applies a :class:`FaultConfig` to what the device sends; one per emulated head."""

    def __init__(self, config: FaultConfig | None = None) -> None:
        self.config = config or FaultConfig()
        seed = self.config.seed
        self._corrupt_rng = np.random.default_rng([seed, _STREAM_CORRUPT])
        self._drop_rng = np.random.default_rng([seed, _STREAM_DROP])
        self._fail_left = dict(self.config.fail_commands)
        self._connections = 0
        self._limit: int | None = None
        self._sent = 0
        self._power_cycled = False

    # ----------------------------------------------------------------- link faults
    def new_connection(self) -> None:
        """A client connected: arm the link drop meant for this connection, if any."""
        drops = self.config.link_drop_after_bytes
        self._limit = drops[self._connections] if self._connections < len(drops) else None
        self._connections += 1
        self._sent = 0

    @property
    def delay_s(self) -> float:
        """How long each reply waits before it is sent."""
        return self.config.delay_ms / 1000.0

    def filter(self, units: Sequence[bytes]) -> tuple[bytes, bool]:
        """Drop and garble the reply lines and frames ``units``; cut the link if due.

        Returns the bytes to send and whether the link drops after them.
        """
        kept = [u for u in units if not self._dropped()]
        data = self._garble(b"".join(kept))
        if self._limit is None:
            self._sent += len(data)
            return data, False
        room = self._limit - self._sent
        if len(data) < room:
            self._sent += len(data)
            return data, False
        self._sent = self._limit
        self._limit = None
        return data[: max(room, 0)], True

    def _dropped(self) -> bool:
        return bool(self.config.drop_p) and bool(self._drop_rng.random() < self.config.drop_p)

    def _garble(self, data: bytes) -> bytes:
        if not self.config.corrupt_p or not data:
            return data
        raw = np.frombuffer(data, dtype=np.uint8).copy()
        hit = self._corrupt_rng.random(raw.size) < self.config.corrupt_p
        if hit.any():
            masks = self._corrupt_rng.integers(1, 256, size=int(hit.sum()), dtype=np.uint8)
            raw[hit] ^= masks
        return raw.tobytes()

    # --------------------------------------------------------------- device faults
    def fails(self, command: str) -> bool:
        """Whether the device must answer ``command`` (e.g. ``PP``, ``$LM``) with a fault."""
        left = self._fail_left.get(command.upper(), 0.0)
        if left <= 0:
            return False
        self._fail_left[command.upper()] = left - 1
        return True

    def power_cycle_due(self, device_seconds: float) -> bool:
        """True once, when the device clock first passes ``power_cycle_after_s``."""
        after = self.config.power_cycle_after_s
        if after is None or self._power_cycled or device_seconds < after:
            return False
        self._power_cycled = True
        return True
