"""``selscan export``: a session in the formats of the field (E57, LAS 1.4, PLY, PCD, XYZ).

:func:`~controller.export.run.export_session` is the entry point. It only reads the session
(:mod:`~controller.export.source`, never the lock), so a finished, interrupted or still running
session can be exported; each format has its own writer module.
"""

from controller.export.errors import ExportInputError, ExportOutputError, ExportUsageError
from controller.export.run import FORMATS, ExportResult, export_session

__all__ = [
    "FORMATS",
    "ExportInputError",
    "ExportOutputError",
    "ExportResult",
    "ExportUsageError",
    "export_session",
]
