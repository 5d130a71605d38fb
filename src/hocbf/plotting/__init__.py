"""Figures of closed-loop runs of any system, from a :class:`hocbf.Trajectory`.

Every plotting function takes ``ax=`` (or ``axes=`` for several panels), draws into it or
into a new figure, and returns the matplotlib Figure; none calls ``plt.show()``. Use
:func:`save` to write a PNG and close the figure. A method keeps its colour and label in
every figure (:data:`METHOD_STYLES`).

Any system, from a Trajectory alone:

=====================================  =========================================
function                               figure
=====================================  =========================================
:func:`plot_trajectory`                states, inputs and bounds, b_i(t), statuses
:func:`plot_path`                      2-D path of a planar system among discs
:func:`animate_planar`                 GIF of a planar system, drawn by a function
=====================================  =========================================

The paper's figures (Figs. 5-9, from its scenarios' ``RunResult`` values) are in
:mod:`hocbf.paper.figures`.
"""

from hocbf.plotting.planar import animate_planar, plot_path
from hocbf.plotting.style import METHOD_STYLES, MethodStyle, PlotError, method_style, save
from hocbf.plotting.trajectory import plot_trajectory, status_events

__all__ = [
    "METHOD_STYLES",
    "MethodStyle",
    "PlotError",
    "animate_planar",
    "method_style",
    "plot_path",
    "plot_trajectory",
    "save",
    "status_events",
]
