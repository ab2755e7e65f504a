"""Small in-process sessions on the emulator (``scansim://``) for controller tests."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from controller.config import SessionConfig, validate_config
from controller.store import SessionStore
from drivers.interface import DeviceInfo, SampleBlock, ScannerDriver, ScanSettings
from selscan.cloud_io import read_cloud
from selscan.windows import ScanWindow
from sim_device.urlhandler import register_url_handler

register_url_handler()

SCENE_WINDOWS = {
    "door": ((-24.0, 24.0), (-21.0, 21.0)),
    "chair": ((-24.0, 24.0), (-21.0, 21.0)),
    "figurine": ((-14.0, 14.0), (-10.0, 10.0)),
}


class AbortAfterCoarse:
    """A job listener that aborts the session once its coarse stage is summarised (pass
    ``listeners=[it]`` and ``on_job=it.attach`` to ``start_session``)."""

    job: Any = None

    def attach(self, job: Any) -> None:
        self.job = job

    def on_job_event(self, event: dict[str, Any]) -> None:
        if event["kind"] == "stage_summary" and event.get("stage") == "coarse":
            self.job.request_abort()


def coarse_samples(
    store: SessionStore, *, probes: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pan, tilt and range (NaN: no return) of every coarse row shot, both passes, in the order
    the session's coarse cloud holds them (one raster's: by tilt, then pan); with ``probes``,
    the probe columns' shots after them, as ``clouds/coarse.ply`` holds them."""
    rasters = [store.read_raster(key) for key in store.coarse_rasters()]
    rows = [r for r in rasters if not r.window.by_columns]
    pan, tilt, rng = (
        np.concatenate([getattr(r, name) for r in rows])
        for name in ("pan_deg", "tilt_deg", "range_m")
    )
    order = np.lexsort((pan, tilt))
    pan, tilt, rng = pan[order], tilt[order], rng[order]
    columns = [r for r in rasters if r.window.by_columns] if probes else []
    for r in columns:
        pan, tilt, rng = (
            np.concatenate([a, b])
            for a, b in zip((pan, tilt, rng), (r.pan_deg, r.tilt_deg, r.range_m), strict=True)
        )
    return pan, tilt, rng


def scansim_url(scene: str = "door", seed: int = 3, **options: object) -> str:
    query = "&".join([f"scene={scene}", f"seed={seed}", *(f"{k}={v}" for k, v in options.items())])
    return f"scansim://?{query}"


def small_config(out: Path, scene: str = "door", **overrides: Any) -> SessionConfig:
    pan, tilt = SCENE_WINDOWS[scene]
    data: dict[str, Any] = {
        "seed": 5,
        "driver": {"url": scansim_url(scene)},
        "coarse": {"pan_deg": list(pan), "tilt_deg": list(tilt), "step_deg": 2.0},
        "fine": {"step_deg": 0.5},
        "roi": {"margin_deg": 0.5},
        "output": {"dir": str(out)},
    }
    for key, value in overrides.items():
        section, _, leaf = key.partition("__")
        if leaf:
            data.setdefault(section, {})[leaf] = value
        else:
            data[section] = value
    return validate_config(data)


def merged_arrays(session_dir: Path) -> dict[str, np.ndarray]:
    cloud = read_cloud(session_dir / "merged.ply")
    return {"xyz": cloud.points, **cloud.attributes}


def assert_same_model(a: Path, b: Path) -> None:
    ma, mb = merged_arrays(a), merged_arrays(b)
    assert ma.keys() == mb.keys()
    for key in ma:
        np.testing.assert_array_equal(ma[key], mb[key], err_msg=key)


class WrappedDriver:
    """A real driver with hooks: count calls and inject faults (a test double around it)."""

    def __init__(
        self,
        inner: ScannerDriver,
        fail_raster: list[Exception] | None = None,
        fail_at_block: int = 1,
    ) -> None:
        self.inner = inner
        self.fail_at_block = fail_at_block
        self.fail_raster = list(fail_raster or [])
        self.safe_stops = 0
        self.rasters = 0

    def open(self) -> DeviceInfo:
        return self.inner.open()

    def close(self) -> None:
        self.inner.close()

    def __enter__(self) -> WrappedDriver:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.safe_stop()
        self.close()

    def identify(self) -> DeviceInfo:
        return self.inner.identify()

    def move_to(self, pan_deg: float, tilt_deg: float) -> None:
        self.inner.move_to(pan_deg, tilt_deg)

    def measure(self) -> Any:
        return self.inner.measure()

    def raster(self, window: ScanWindow, *, start_row: int = 0) -> Iterator[SampleBlock]:
        self.rasters += 1
        inner = self.inner.raster(window, start_row=start_row)
        fault = self.fail_raster.pop(0) if self.fail_raster else None

        def rows() -> Iterator[SampleBlock]:
            for i, block in enumerate(inner):
                if fault is not None and i == self.fail_at_block:
                    self.inner.abort()
                    for _ in inner:  # let the real stream wind down
                        pass
                    raise fault
                yield block

        return rows()

    def abort(self) -> None:
        self.inner.abort()

    def safe_stop(self) -> None:
        self.safe_stops += 1
        self.inner.safe_stop()

    def device_seconds(self) -> float:
        return self.inner.device_seconds()

    def set_scan(self, settings: ScanSettings) -> DeviceInfo:
        return self.inner.set_scan(settings)
