"""The reproduction report: Markdown rendered from the summary of :func:`pdpso.paper.reproduce`.

:mod:`~pdpso.paper.report.page` lays out the page; every sentence on it that states a finding is
chosen
by the run's numbers in :mod:`~pdpso.paper.report.findings`, whose tolerances say what each word
means.
"""

from pdpso.paper.report.page import FIGURE_TITLES, render_report

__all__ = ["FIGURE_TITLES", "render_report"]
