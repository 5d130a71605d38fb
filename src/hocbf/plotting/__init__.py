"""Figures of closed-loop runs: any :class:`hocbf.Trajectory`, and the paper's Section 5.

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

The paper's figures, from ``RunResult`` values (hocbf.scenarios):

=====================================  =========================================
function                               paper figure
=====================================  =========================================
:func:`plot_paths`                     Fig. 5, end-effector paths
:func:`plot_barriers`                  Fig. 6, b_i(t) and psi_1^i(t)
:func:`plot_inputs`                    one panel of Figs. 7-8, torques and bounds
:func:`plot_inputs_comparison`         Figs. 7-8, (a) proposed, (b) baseline
:func:`plot_gain`                      k_F(t), b_F(t) of Theorem 1
:func:`plot_bound_study`               Fig. 9, different input bounds
:func:`animate_arm`                    animated GIF of the arm
=====================================  =========================================
"""

from hocbf.plotting.animation import animate_arm
from hocbf.plotting.barriers import plot_barriers
from hocbf.plotting.bound_study import describe_bounds, plot_bound_study
from hocbf.plotting.gain import plot_gain
from hocbf.plotting.inputs import plot_inputs, plot_inputs_comparison
from hocbf.plotting.paths import plot_paths
from hocbf.plotting.planar import animate_planar, plot_path
from hocbf.plotting.style import METHOD_STYLES, MethodStyle, PlotError, method_style, save
from hocbf.plotting.trajectory import plot_trajectory, status_events

__all__ = [
    "METHOD_STYLES",
    "MethodStyle",
    "PlotError",
    "animate_arm",
    "animate_planar",
    "describe_bounds",
    "method_style",
    "plot_barriers",
    "plot_bound_study",
    "plot_gain",
    "plot_inputs",
    "plot_inputs_comparison",
    "plot_path",
    "plot_paths",
    "plot_trajectory",
    "save",
    "status_events",
]
