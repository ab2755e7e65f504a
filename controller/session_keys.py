"""The names of what a session stores: one typed key per artifact, its path computed here once.

A key is what the job and the readers of a session speak in; :class:`~controller.store.SessionStore`
turns it into a file. Raster keys are ``coarse`` (and ``coarse-W<window>`` for the rasters of a
second coarse pass) and ``L<level>-R<roi>-W<window>``, model keys ``coarse`` and
``L<level>-R<roi>`` (the source cloud the map was trained on), plan keys ``level-<L>`` (and
``coarse-second-pass.json``, the one plan of the coarse stage). Each key parses its own name
back (``parse``), so no reader needs a pattern.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import ClassVar

RASTERS = "rasters"
MODELS = "models"
PLANS = "plans"
CLOUDS = "clouds"
MERGED = "merged.ply"
QUARANTINE = "quarantine"

_FINE_RASTER = re.compile(r"^L(\d+)-R(\d+)-W(\d+)$")
_COARSE_PASS = re.compile(r"^coarse-W(\d+)$")
_FINE_MODEL = re.compile(r"^L(\d+)-R(\d+)$")
_PLAN = re.compile(r"^level-(\d+)\.json$")
COARSE = "coarse"


@dataclass(frozen=True)
class RasterKey:
    """One raster: the coarse scan (level 0, ROI -1, window 0; a second pass's rasters window
    1 and up) or one fine window."""

    level: int
    roi_id: int
    window: int

    COARSE: ClassVar[RasterKey]

    @classmethod
    def fine(cls, level: int, roi_id: int, window: int) -> RasterKey:
        """The raster of window ``window`` of ROI ``roi_id`` at ``level`` (1 and up)."""
        if level < 1:
            raise ValueError(f"a fine raster is at level 1 or above, not {level}")
        return cls(level, roi_id, window)

    @classmethod
    def coarse_pass(cls, window: int) -> RasterKey:
        """Raster ``window`` (1 and up) of the coarse stage's second pass
        (:mod:`controller.coarse_passes`); the first pass is :attr:`COARSE`."""
        if window < 1:
            raise ValueError(f"a second-pass coarse raster is numbered from 1, not {window}")
        return cls(0, -1, window)

    @property
    def is_coarse(self) -> bool:
        """Whether this is the coarse scan."""
        return self.level == 0

    @property
    def name(self) -> str:
        """The raster's directory name inside ``rasters/``."""
        if self.is_coarse:
            return COARSE if self.window == 0 else f"{COARSE}-W{self.window:03d}"
        return f"L{self.level}-R{self.roi_id:04d}-W{self.window:03d}"

    @property
    def relpath(self) -> str:
        """The raster's directory, relative to the session root."""
        return f"{RASTERS}/{self.name}"

    @classmethod
    def parse(cls, name: str) -> RasterKey | None:
        """The key of a directory name in ``rasters/``, or None when it is not one."""
        if name == COARSE:
            return cls.COARSE
        second = _COARSE_PASS.match(name)
        if second is not None and int(second.group(1)) >= 1:
            key = cls.coarse_pass(int(second.group(1)))
            return key if key.name == name else None
        match = _FINE_RASTER.match(name)
        if match is None or int(match.group(1)) < 1:
            return None
        key = cls(int(match.group(1)), int(match.group(2)), int(match.group(3)))
        return key if key.name == name else None  # one spelling per key (no "L01-...")


RasterKey.COARSE = RasterKey(0, -1, 0)


@dataclass(frozen=True)
class ModelKey:
    """The map trained on one source cloud: the coarse scan (level 0) or one ROI's fine cloud.

    The map of a source at level ``L`` starts the selection of level ``L + 1``.
    """

    source_level: int
    roi_id: int

    COARSE: ClassVar[ModelKey]

    @property
    def name(self) -> str:
        """The model's file stem inside ``models/``."""
        if self.source_level == 0:
            return COARSE
        return f"L{self.source_level}-R{self.roi_id:04d}"

    @property
    def relpath(self) -> str:
        """The model's file, relative to the session root."""
        return f"{MODELS}/{self.name}.npz"

    @classmethod
    def parse(cls, filename: str) -> ModelKey | None:
        """The key of a file name in ``models/``, or None when it is not one."""
        stem, dot, ext = filename.rpartition(".")
        if not dot or ext != "npz":
            return None
        if stem == COARSE:
            return cls.COARSE
        match = _FINE_MODEL.match(stem)
        if match is None or int(match.group(1)) < 1:
            return None
        key = cls(int(match.group(1)), int(match.group(2)))
        return key if key.name == stem else None


ModelKey.COARSE = ModelKey(0, -1)


@dataclass(frozen=True, order=True)
class PlanKey:
    """The ROI plan of one level (1 and up)."""

    level: int

    @property
    def relpath(self) -> str:
        """The plan's file, relative to the session root."""
        return f"{PLANS}/level-{self.level}.json"

    @classmethod
    def parse(cls, filename: str) -> PlanKey | None:
        """The key of a file name in ``plans/``, or None when it is not one."""
        match = _PLAN.match(filename)
        if match is None or int(match.group(1)) < 1:
            return None
        key = cls(int(match.group(1)))
        return key if key.relpath == f"{PLANS}/{filename}" else None


#: The coarse stage's second pass as planned (its rasters' windows in scan order), written once
#: before its first raster begins, so a resume or rebuild shoots the same rasters.
SECOND_PASS_PLAN = f"{PLANS}/{COARSE}-second-pass.json"


def stage_cloud_relpath(level: int) -> str:
    """The cloud of one stage: ``clouds/coarse.ply`` (level 0) or ``clouds/level-<L>.ply``."""
    return f"{CLOUDS}/{COARSE}.ply" if level == 0 else f"{CLOUDS}/level-{level}.ply"
