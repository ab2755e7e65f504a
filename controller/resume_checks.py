"""What a resumed session must still share with the run that started it.

A session's data is only consistent if every run used the same settings and the same head:
rows from another unit (another serial number, another resolution) or from edited settings
would be merged silently into a model that no single scan produced. The manifest keeps a
digest of each config section at creation; a resume compares them, and compares the head it
connects to with the one recorded.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

from controller.errors import ConfigError

IGNORED = {"driver": {"url"}}  # a head may come back at another URL (--device)
DEVICE_KEYS = ("model", "serial", "protocol_version")


def config_digests(config: dict[str, Any]) -> dict[str, str]:
    """A short digest per top-level config key (the URL left out), stored in the manifest."""
    digests = {}
    for key, value in sorted(config.items()):
        if isinstance(value, dict):
            value = {k: v for k, v in value.items() if k not in IGNORED.get(key, set())}
        text = json.dumps(value, sort_keys=True, default=str)
        digests[key] = hashlib.sha256(text.encode()).hexdigest()[:16]
    return digests


def check_same_config(manifest: dict[str, Any], config: dict[str, Any], where: str) -> None:
    """Refuse to resume when the stored config differs from the one the session started with.

    Raises
    ------
    ConfigError
        Naming the changed sections.
    """
    started = manifest.get("config_digests")
    if not isinstance(started, dict):
        return  # a session from before digests were kept
    now = config_digests(config)
    changed = sorted(k for k in set(started) | set(now) if started.get(k) != now.get(k))
    if changed:
        raise ConfigError(
            f"{where}: the configuration was changed since the session started "
            f"({', '.join(changed)}): a resumed session must keep its settings; restore them "
            "or start a new session with `selscan run`"
        )


#: Settings added after sessions were first stored, with the value that reproduces what a
#: session started before them did. A manifest keeps the whole validated config, so a key
#: missing from its section means the session began before the key existed.
STARTED_WITHOUT: tuple[tuple[str, str, Any], ...] = (
    ("gng", "adapt_epochs", 0),  # its maps were grown only
    ("fine", "planner", "strategy"),  # its levels scanned the rule's own windows
    ("fine", "columns", False),
    ("coarse", "dense_rows", False),  # its coarse rows were shot at the coarse step
    ("coarse", "two_pass", False),  # its coarse raster was shot in one pass
    ("coarse", "probe_gaps", False),  # its second pass had no probe columns
    ("coarse", "second_pass", "returns"),  # its rows between were shot wherever it returned
)


def as_it_started(config: dict[str, Any]) -> dict[str, Any]:
    """The recorded config with the settings added since it was stored set as it ran then.

    A resumed session must go on as it began: an older session's remaining levels are then
    modelled and planned as its first ones were, not by newer defaults.
    """
    data = dict(config)
    for section, key, value in STARTED_WITHOUT:
        recorded = data.get(section)
        if isinstance(recorded, dict) and key not in recorded:
            data[section] = {**recorded, key: value}
    return data


class SameDeviceCheck:
    """A job listener: on ``connected``, refuse a head other than the one recorded."""

    def __init__(self, recorded: dict[str, Any] | None) -> None:
        self.recorded = recorded or {}

    def on_job_event(self, event: dict[str, Any]) -> None:
        """Raise ConfigError when the connected head is not the session's."""
        if event.get("kind") != "connected" or not self.recorded:
            return
        device = event.get("device") or {}
        differ = [k for k in DEVICE_KEYS if device.get(k) != self.recorded.get(k)]
        for axis in ("pan", "tilt"):
            was = (self.recorded.get(axis) or {}).get("resolution_deg")
            if was is not None and (device.get(axis) or {}).get("resolution_deg") != was:
                differ.append(f"{axis} resolution")
        if differ:
            want = f"{self.recorded.get('model')} {self.recorded.get('serial')}"
            got = f"{device.get('model')} {device.get('serial')}"
            raise ConfigError(
                f"this session was acquired with {want}, but {got} answers now "
                f"({', '.join(differ)} differ): resume on the original head, or start a new "
                "session"
            )
