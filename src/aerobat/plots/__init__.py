"""Figures of a design, one module per figure (seed Fig. 2C and 2D so far).

Every figure function takes computed results (:mod:`aerobat.analysis`) and returns a
:class:`matplotlib.figure.Figure` on the Agg canvas; :func:`save_figure` writes it atomically.
No pyplot: figures never touch the global backend or state of the session that imports this.
"""

from aerobat.plots.common import save_figure
from aerobat.plots.sensitivity import sensitivity_figure
from aerobat.plots.wingbeat import wingbeat_figure

__all__ = ["save_figure", "sensitivity_figure", "wingbeat_figure"]
