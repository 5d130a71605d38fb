"""The paper's figures, from :class:`~hocbf.paper.scenarios.RunResult` values.

Drawn with :mod:`hocbf.plotting`'s conventions (``ax=``, returned Figures, one style per
method); figures of any system from a Trajectory alone live there.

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
:func:`plot_stress_map`                ``hocbf stress`` heat maps
=====================================  =========================================
"""

from hocbf.paper.figures.animation import animate_arm
from hocbf.paper.figures.barriers import plot_barriers
from hocbf.paper.figures.bound_study import describe_bounds, plot_bound_study
from hocbf.paper.figures.gain import plot_gain
from hocbf.paper.figures.inputs import plot_inputs, plot_inputs_comparison
from hocbf.paper.figures.paths import plot_paths
from hocbf.paper.figures.stress import plot_stress_map

__all__ = [
    "animate_arm",
    "describe_bounds",
    "plot_barriers",
    "plot_bound_study",
    "plot_gain",
    "plot_inputs",
    "plot_inputs_comparison",
    "plot_paths",
    "plot_stress_map",
]
