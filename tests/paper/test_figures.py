"""hocbf.paper.figures: each figure has its panels and lines, honours ax=, and files are written.

The runs are synthetic: an end-effector path that bends around the discs by a chosen
amount, joint angles from inverse kinematics of that path, made-up torques and
diagnostics. They are consistent in shape and meaning, not solutions of the dynamics.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from PIL import Image  # noqa: E402

from hocbf.models.planar_arm import PlanarArm3  # noqa: E402
from hocbf.paper.figures import (  # noqa: E402
    animate_arm,
    describe_bounds,
    plot_barriers,
    plot_bound_study,
    plot_gain,
    plot_inputs,
    plot_inputs_comparison,
    plot_paths,
)
from hocbf.paper.scenarios.run_result import Obstacle, RunResult  # noqa: E402
from hocbf.plotting import PlotError, method_style, save  # noqa: E402
from hocbf.qp import QPStatus  # noqa: E402
from hocbf.sim.trajectory import Trajectory  # noqa: E402

ARM = PlanarArm3()
TWO_DISCS = (Obstacle((-1.0, 2.0), 0.1), Obstacle((-0.6, 2.2), 0.1))
START, END = np.array([-0.12, 2.44]), np.array([-1.4, 1.8])
K1 = 14.0


def inverse_kinematics(p: np.ndarray) -> np.ndarray:
    """q with ARM.end_effector(q) = p: link 3 points radially, elbow on one side."""
    L1, L2, L3 = ARM.params.L
    th3 = np.arctan2(-p[0], p[1])  # angles from +y, counter-clockwise
    w = p - L3 * np.array([-np.sin(th3), np.cos(th3)])
    d = np.linalg.norm(w)
    cos_e = np.clip((d**2 - L1**2 - L2**2) / (2 * L1 * L2), -1.0, 1.0)
    elbow = np.arccos(cos_e)
    phi_w = np.arctan2(-w[0], w[1])
    th1 = phi_w - np.arctan2(L2 * np.sin(elbow), L1 + L2 * np.cos(elbow))
    th2 = th1 + elbow
    return np.array([th1, th2 - th1, th2 - th3])


def synthetic_run(
    method: str,
    clearance: float,
    n_steps: int = 300,
    duration: float = 6.0,
    obstacles: tuple[Obstacle, ...] = TWO_DISCS,
    infeasible: tuple[slice, ...] = (),
    u_max: float = 5.0,
    time_varying: bool = False,
    filtered: bool = True,
    scenario: str = "case2",
) -> RunResult:
    """A run whose path bends ``clearance`` m away from the reference at every disc."""
    t = np.linspace(0.0, duration, n_steps + 1)
    s = 3 * (t / duration) ** 2 - 2 * (t / duration) ** 3
    ref = START + s[:, None] * (END - START)
    normal = np.array([-(END - START)[1], (END - START)[0]]) / np.linalg.norm(END - START)
    bend = np.zeros_like(s)
    for obs in obstacles:
        s_i = np.dot(np.asarray(obs.center) - START, END - START) / np.dot(END - START, END - START)
        bend += clearance * np.exp(-(((s - s_i) / 0.07) ** 2))
    ee = ref + bend[:, None] * normal
    q = np.array([inverse_kinematics(p) for p in ee])
    qd = np.gradient(q, t, axis=0)
    b = np.stack([np.sum((ee - o.center) ** 2, axis=1) - o.radius**2 for o in obstacles], axis=1)
    psi1 = np.gradient(b, t, axis=0) + K1 * b

    tk = t[:-1]
    if time_varying:
        upper = np.repeat((u_max - 1.5 * np.sin(0.8 * tk))[:, None], 3, axis=1)
    else:
        upper = np.full((n_steps, 3), u_max)
    lower = -upper
    u_nom = np.stack([4 * np.sin(1.1 * tk), 3 * np.cos(0.7 * tk), 6 * np.sin(0.5 * tk + 1)], 1)
    u = np.clip(u_nom, lower, upper)
    mask = np.zeros(n_steps, dtype=bool)
    for sl in infeasible:
        mask[sl] = True
    u[mask] = upper[mask]

    nearest = np.argmin(b[:-1], axis=1)
    active = (b[:-1].min(axis=1) < 0.25) & filtered
    status = np.array(
        [
            QPStatus.INFEASIBLE if bad else QPStatus.OPTIMAL if act else QPStatus.NOT_ACTIVE
            for bad, act in zip(mask, active, strict=True)
        ],
        dtype=object,
    )
    info: dict[str, np.ndarray] = {}
    if filtered:
        b_min = b[:-1].min(axis=1)
        info["k_F"] = np.where(active, 1.85 + 3.0 * np.exp(-b_min / 0.02), np.nan)
        info["b_F"] = np.where(active, 0.5 * b_min + 0.05 * np.cos(tk), np.nan)
        info["active_index"] = np.where(active, nearest, -1)
        remark2 = np.zeros(n_steps, dtype=bool)
        remark2[np.flatnonzero(active)[::25]] = True
        info["remark2"] = remark2
    traj = Trajectory(t, np.hstack([q, qd]), u, u_nom, status, info, {"dt": t[1] - t[0]})
    return RunResult(scenario, method, traj, obstacles, b, psi1, ee, ref, lower, upper)


@pytest.fixture(scope="module")
def runs() -> dict[str, RunResult]:
    return {
        "proposed": synthetic_run("proposed", 0.14),
        "no_feasibility_constraint": synthetic_run(
            "no_feasibility_constraint", 0.105, infeasible=(slice(80, 95), slice(190, 193))
        ),
        "unfiltered": synthetic_run("unfiltered", 0.0, filtered=False),
    }


@pytest.fixture(autouse=True)
def close_figures():
    yield
    plt.close("all")


def gids(ax, prefix: str) -> list:
    return [line for line in ax.get_lines() if str(line.get_gid()).startswith(prefix)]


def test_plot_paths_draws_one_line_per_run_with_reference_start_and_discs(runs):
    fig = plot_paths(list(runs.values()))
    assert isinstance(fig, Figure) and len(fig.axes) == 1
    ax = fig.axes[0]
    assert len(gids(ax, "path:")) == 3
    assert len(gids(ax, "reference")) == 1 and len(gids(ax, "start")) == 1
    assert sum(p.get_label() == "obstacle" for p in ax.patches) == 1
    assert len(ax.patches) == 2 * len(TWO_DISCS)  # shaded disc + rim per obstacle


def test_plot_paths_draws_into_the_given_axes(runs):
    fig, (left, right) = plt.subplots(1, 2)
    assert plot_paths([runs["proposed"]], ax=right) is fig
    assert len(gids(right, "path:")) == 1 and not left.get_lines()


def test_plot_barriers_draws_each_obstacle_of_each_run_on_both_panels(runs):
    fig = plot_barriers(list(runs.values()))
    assert len(fig.axes) == 4  # b, psi1 and their zoom panels
    ax_b, ax_psi = fig.axes[0], fig.axes[2]
    assert len(gids(ax_b, "b:")) == 3 * 2 and len(gids(ax_psi, "psi1:")) == 3 * 2
    assert len(gids(ax_b, "zero")) == 1


def test_plot_barriers_zoom_panel_contains_the_closest_approach_to_zero(runs):
    fig = plot_barriers([runs["proposed"]])
    zoom_b = fig.axes[1]
    b = runs["proposed"].b
    y0, y1 = zoom_b.get_ylim()
    assert y0 < 0.0 < y1 and y0 <= b.min() <= y1 and y1 < 0.1 * b.max()


def test_plot_barriers_without_zoom_uses_two_given_axes(runs):
    fig, axes = plt.subplots(2, 1)
    assert plot_barriers(runs["proposed"], axes=axes, zoom=False) is fig
    assert len(gids(axes[0], "b:")) == 2
    with pytest.raises(PlotError, match="needs 4"):
        plot_barriers(runs["proposed"], axes=axes)


def test_plot_inputs_marks_every_infeasible_step(runs):
    run = runs["no_feasibility_constraint"]
    fig = plot_inputs(run)
    ax = fig.axes[0]
    (rug,) = gids(ax, "infeasible")
    assert len(rug.get_xdata()) == run.infeasible.sum() == 18
    assert len(gids(ax, "u")) == 3
    assert "18 infeasible QPs" in ax.get_title()


def test_plot_inputs_draws_time_varying_bounds_step_by_step():
    run = synthetic_run("proposed", 0.14, time_varying=True)
    fig, ax = plt.subplots()
    assert plot_inputs(run, ax=ax) is fig
    lower_line = gids(ax, "bound")[0]  # shared by all joints: one pair
    assert len(gids(ax, "bound")) == 2
    np.testing.assert_allclose(lower_line.get_ydata()[:-1], run.lower[:, 0])
    assert len(gids(ax, "infeasible")[0].get_xdata()) == 0


def test_plot_inputs_comparison_stacks_proposed_over_baseline_on_one_scale(runs):
    fig = plot_inputs_comparison(runs["proposed"], runs["no_feasibility_constraint"])
    ax_a, ax_b = fig.axes
    assert ax_a.get_title().startswith("(a) proposed") and ax_b.get_title().startswith("(b)")
    assert ax_a.get_ylim() == ax_b.get_ylim()
    assert len(gids(ax_b, "infeasible")[0].get_xdata()) == 18


def test_plot_inputs_draws_one_bound_pair_per_joint_when_joints_differ(runs):
    run = runs["proposed"]
    scale = np.array([1.0, 0.8, 0.6])
    per_joint = RunResult(
        run.scenario,
        run.method,
        run.trajectory,
        run.obstacles,
        run.b,
        run.psi1,
        run.ee,
        run.ee_ref,
        run.lower * scale,
        run.upper * scale,
    )
    ax = plot_inputs(per_joint).axes[0]
    assert len(gids(ax, "bound")) == 2 * 3


def test_plot_inputs_comparison_keeps_both_panels_tall_when_nothing_is_infeasible(runs):
    # an empty tick line once collapsed constrained layout (axes squeezed to a sliver)
    fig = plot_inputs_comparison(runs["proposed"], runs["proposed"])
    fig.canvas.draw()
    assert all(ax.get_position().height > 0.25 for ax in fig.axes)


def test_plot_gain_splits_k_F_by_active_obstacle_and_marks_remark2(runs):
    run = runs["proposed"]
    fig = plot_gain(run)
    ax_k, ax_b = fig.axes
    assert {line.get_gid() for line in gids(ax_k, "k_F")} == {"k_F:1", "k_F:2"}
    assert len(gids(ax_b, "b_F")) == 2
    (ticks,) = gids(ax_k, "remark2")
    assert len(ticks.get_xdata()) == run.trajectory.info["remark2"].sum() > 0


def test_plot_gain_without_active_index_draws_one_line_and_notes_missing_keys(runs):
    run = runs["proposed"]
    info = {"k_F": np.asarray(run.trajectory.info["k_F"])}
    traj = Trajectory(
        run.trajectory.t,
        run.trajectory.x,
        run.trajectory.u,
        run.trajectory.u_nom,
        run.trajectory.status,
        info,
    )
    bare = RunResult(
        run.scenario,
        run.method,
        traj,
        run.obstacles,
        run.b,
        run.psi1,
        run.ee,
        run.ee_ref,
        run.lower,
        run.upper,
    )
    fig, axes = plt.subplots(2, 1)
    assert plot_gain(bare, axes=axes) is fig
    assert len(gids(axes[0], "k_F")) == 1 and not gids(axes[1], "b_F")
    assert "b_F" in axes[1].texts[0].get_text()


def test_plot_bound_study_puts_fixed_and_time_varying_cases_in_their_columns():
    cases = [synthetic_run("proposed", 0.14, u_max=m, n_steps=120) for m in (5.0, 4.0, 3.0)]
    cases.append(synthetic_run("proposed", 0.14, n_steps=120, time_varying=True))
    fig = plot_bound_study(cases)
    assert len(fig.axes) == 7
    ax_a, b_u1, c_u1 = fig.axes[0], fig.axes[1], fig.axes[4]
    assert len(gids(ax_a, "path:")) == 4
    assert len(gids(b_u1, "u1:")) == 3 and len(gids(c_u1, "u1:")) == 1
    assert [describe_bounds(c) for c in cases][1:] == [
        "$u_{min} = -4$ N m",
        "$u_{min} = -3$ N m",
        "time-varying bounds",
    ]


def test_save_writes_a_png_and_closes_the_figure(runs, tmp_path):
    fig = plot_paths(list(runs.values()))
    out = save(fig, tmp_path / "sub" / "paths.png")
    assert out.stat().st_size > 1000
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not plt.fignum_exists(fig.number)


def test_animate_arm_writes_the_requested_number_of_frames(runs, tmp_path):
    out = animate_arm(
        runs["proposed"], tmp_path / "arm.gif", max_frames=12, ghost=runs["unfiltered"]
    )
    with Image.open(out) as gif:
        assert gif.n_frames == 12


def test_animate_arm_subsamples_a_long_run_to_its_frame_budget(tmp_path):
    # (its speed is a benchmark matter, not a unit test's: the machine may be loaded)
    run = synthetic_run("proposed", 0.14, n_steps=10_000, duration=10.0)
    with Image.open(animate_arm(run, tmp_path / "long.gif", ghost=run)) as gif:
        assert gif.n_frames == 120


def test_animate_arm_uses_every_sample_of_a_short_run(tmp_path):
    run = synthetic_run("proposed", 0.14, n_steps=9)
    with Image.open(animate_arm(run, tmp_path / "short.gif", max_frames=120)) as gif:
        assert gif.n_frames == 10


def test_bad_arguments_raise_value_errors_that_name_the_problem(runs, tmp_path):
    with pytest.raises(ValueError, match="at least one RunResult"):
        plot_paths([])
    with pytest.raises(PlotError, match="max_frames"):
        animate_arm(runs["proposed"], tmp_path / "x.gif", max_frames=0)
    with pytest.raises(PlotError, match="one entry per run"):
        plot_bound_study([runs["proposed"]], labels=["a", "b"])


def test_unknown_methods_get_a_stable_style_and_readable_label():
    assert method_style("my_method") == method_style("my_method")
    assert method_style("my_method").label == "my method"
    assert method_style("proposed").label == "proposed (QP 55/60)"
