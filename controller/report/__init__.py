"""``selscan report``: figures like the paper's Figs. 2-5 and one self-contained HTML page.

:func:`write_report` is the entry point; :mod:`~controller.report.data` reads the session,
:mod:`~controller.report.figures` describes the figures, :mod:`~controller.report.render_mpl`
and :mod:`~controller.report.render_o3d` draw them and :mod:`~controller.report.page` writes
the page.
"""

from controller.report.build import (
    RENDERERS,
    RendererUnavailable,
    Report,
    ReportOutputError,
    write_report,
)
from controller.report.data import ReportInputError

__all__ = [
    "RENDERERS",
    "RendererUnavailable",
    "Report",
    "ReportInputError",
    "ReportOutputError",
    "write_report",
]
