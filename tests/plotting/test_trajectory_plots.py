"""plot_trajectory, plot_path and animate_planar: drawn from a Trajectory alone."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import casadi as ca
import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402
from PIL import Image  # noqa: E402

from hocbf import HOCBF, HOCBFFilter, InputBounds, Linear, QPStatus, simulate  # noqa: E402
from hocbf.models.double_integrator import disc_obstacle, double_integrator  # noqa: E402
from hocbf.plotting import (  # noqa: E402
    PlotError,
    animate_planar,
    plot_path,
    plot_trajectory,
    save,
    status_events,
)

DISCS = [((1.0, 0.05), 0.3), ((2.0, 0.6), 0.25)]
BOUNDS = InputBounds([-1.0, -1.0], [1.0, 1.0])


@pytest.fixture(scope="module")
def run():
    system = double_integrator(2)
    barriers = [
        HOCBF(system, disc_obstacle(c, r), [Linear(2.0), Linear(2.0)], name=f"disc{i + 1}")
        for i, (c, r) in enumerate(DISCS)
    ]
    flt = HOCBFFilter(system, barriers, BOUNDS, compile="vm")
    goal = np.array([3.0, 0.3])

    def controller(t, x):
        return np.clip(3.0 * (goal - x[:2]) - 2.5 * x[2:], -1.0, 1.0)

    traj = simulate(system, controller, flt, x0=[0, 0, 0, 0], dt=0.02, duration=4.0)
    yield traj, barriers
    plt.close("all")


def lines_by_gid(ax):
    return {line.get_gid(): line for line in ax.get_lines() if line.get_gid()}


def with_events(traj):
    """The run with statuses and flags set at known steps (2 infeasible, 3 Remark 2...)."""
    status = traj.status.copy()
    status[[10, 11]] = QPStatus.INFEASIBLE
    status[40] = QPStatus.OVERLAP
    status[50] = QPStatus.FAILED
    fallback = np.zeros(traj.n_steps, dtype=bool)
    fallback[[10, 11, 50]] = True
    remark2 = np.full((traj.n_steps, 2), np.nan)  # per barrier, NaN where not active
    remark2[20:40] = 0.0
    remark2[[25, 26], 0] = 1.0
    remark2[30, 1] = 1.0
    info = {**traj.info, "fallback": fallback, "remark2": remark2}
    return replace(traj, status=status, info=info)


def test_plot_trajectory_has_state_input_barrier_and_status_panels(run):
    traj, barriers = run
    fig = plot_trajectory(traj, barriers, BOUNDS)
    assert len(fig.axes) == 4
    states, inputs, barrier_ax, timeline = fig.axes
    assert set(lines_by_gid(states)) == {"x:1", "x:2", "x:3", "x:4"}
    assert {"u:1", "u:2", "u_nom:1", "u_nom:2", "lower:1", "upper:2"} <= set(lines_by_gid(inputs))
    assert set(lines_by_gid(barrier_ax)) == {"b:disc1", "b:disc2", "zero"}
    assert [t.get_text() for t in barrier_ax.get_legend().get_texts()] == ["$b$ disc1", "$b$ disc2"]
    assert timeline.get_xlabel() == "t [s]"
    assert states.get_ylabel() == "state" and inputs.get_ylabel() == "input"


def test_barrier_lines_are_b_at_every_sample(run):
    traj, barriers = run
    lines = lines_by_gid(plot_trajectory(traj, barriers).axes[2])
    for barrier in barriers:
        line = lines[f"b:{barrier.name}"]
        np.testing.assert_array_equal(line.get_xdata(), traj.t)
        expected = [barrier.value(x) for x in traj.x]
        np.testing.assert_allclose(line.get_ydata(), expected, rtol=1e-12, atol=1e-14)


def test_inputs_are_drawn_as_held_steps_with_u_nom_and_the_bounds(run):
    traj, _ = run
    lines = lines_by_gid(plot_trajectory(traj, bounds=BOUNDS).axes[1])
    u = lines["u:2"]
    assert u.get_drawstyle() == "steps-post"
    np.testing.assert_array_equal(u.get_ydata()[:-1], traj.u[:, 1])
    np.testing.assert_array_equal(lines["u_nom:1"].get_ydata()[:-1], traj.u_nom[:, 0])
    assert np.all(lines["upper:1"].get_ydata() == 1.0)
    assert np.all(lines["lower:2"].get_ydata() == -1.0)
    assert lines["u_nom:1"].get_linestyle() == "--"


def test_time_varying_bounds_are_drawn_at_each_step(run):
    traj, _ = run
    bounds = InputBounds.time_varying(lambda t: ([-1.0 - t, -1.0], [1.0 + t, 1.0]))
    lines = lines_by_gid(plot_trajectory(traj, bounds=bounds).axes[1])
    np.testing.assert_allclose(lines["upper:1"].get_ydata()[:-1], 1.0 + traj.t[:-1])


def test_without_barriers_there_are_three_panels(run):
    traj, _ = run
    fig = plot_trajectory(traj)
    assert len(fig.axes) == 3
    assert len(lines_by_gid(fig.axes[1])) == 4  # u and u_nom of two inputs, no bounds


def test_status_events_count_each_kind_and_any_barrier_for_remark2(run):
    traj, _ = run
    events = status_events(with_events(traj))
    counts = {key: int(mask.sum()) for key, mask in events.items()}
    n_opt = sum(s is QPStatus.OPTIMAL for s in with_events(traj).status)
    assert counts == {
        "optimal": n_opt,
        "infeasible": 2,
        "failed": 1,
        "fallback": 3,
        "remark2": 3,
        "overlap": 1,
    }


def test_the_status_timeline_labels_rows_with_counts_and_spans_the_steps(run):
    traj, _ = run
    timeline = plot_trajectory(with_events(traj)).axes[-1]
    labels = [t.get_text() for t in timeline.get_yticklabels()]
    assert labels[1:] == [
        "infeasible (2)",
        "solver failed (1)",
        "fallback input (3)",
        "Remark 2 (3)",
        "overlap (1)",
    ]
    bars = {c.get_gid(): c for c in timeline.collections}
    infeasible = bars["status:infeasible"].get_paths()
    assert len(infeasible) == 1  # steps 10 and 11 form one span from t[10] to t[12]
    xs = infeasible[0].vertices[:, 0]
    assert xs.min() == pytest.approx(traj.t[10]) and xs.max() == pytest.approx(traj.t[12])
    assert len(bars["status:remark2"].get_paths()) == 2  # steps 25-26 and step 30


def test_the_figure_renders_to_a_png(run, tmp_path):
    traj, barriers = run
    fig = plot_trajectory(with_events(traj), barriers, BOUNDS, title="run")
    width, height = fig.get_size_inches() * 50
    image = np.asarray(Image.open(save(fig, tmp_path / "t", dpi=50)).convert("L"))
    assert abs(image.shape[0] - height) <= 1 and abs(image.shape[1] - width) <= 1
    assert image.min() < 100 and image.max() > 200  # ink on paper, not a blank image


def test_plot_trajectory_rejects_the_wrong_number_of_axes(run):
    traj, barriers = run
    _, axes = plt.subplots(3)
    with pytest.raises(PlotError, match="needs 4 matplotlib Axes"):
        plot_trajectory(traj, barriers, axes=axes)


def test_plot_trajectory_needs_a_trajectory():
    with pytest.raises(TypeError, match="needs a hocbf.Trajectory"):
        plot_trajectory([1, 2, 3])


def test_plot_path_draws_the_path_its_ends_the_discs_and_marked_steps(run):
    traj, _ = run
    events_traj = with_events(traj)
    fig = plot_path(events_traj, position=(0, 1), discs=DISCS)
    ax = fig.axes[0]
    lines = lines_by_gid(ax)
    np.testing.assert_array_equal(lines["path"].get_xdata(), traj.x[:, 0])
    np.testing.assert_array_equal(lines["end"].get_ydata(), [traj.x[-1, 1]])
    np.testing.assert_array_equal(lines["infeasible"].get_xdata(), traj.x[[10, 11, 50], 0])
    circles = [p for p in ax.patches if isinstance(p, Circle)]
    assert {(c.center, c.radius) for c in circles} == {((1.0, 0.05), 0.3), ((2.0, 0.6), 0.25)}
    assert ax.get_aspect() == 1.0


def test_plot_path_rejects_a_position_outside_the_state(run):
    traj, _ = run
    with pytest.raises(PlotError, match=r"distinct state indices in \[0, 4\)"):
        plot_path(traj, position=(0, 4))


def test_animate_planar_writes_one_frame_per_sample_and_clears_each_frame(run, tmp_path):
    traj, _ = run
    calls, children = [], []

    def draw(ax, t, x):
        calls.append(t)
        children.append(len(ax.get_children()))  # what the last frame left behind
        return [ax.add_patch(Circle((x[0], x[1]), 0.1, color="black"))]

    path = animate_planar(traj, draw, tmp_path / "run.gif", discs=DISCS, max_frames=8)
    with Image.open(path) as gif:
        assert gif.n_frames == 8
        gif.seek(0)
        first = np.asarray(gif.convert("L"), dtype=float)
        gif.seek(7)
        last = np.asarray(gif.convert("L"), dtype=float)
    assert calls[0] == 0.0 and calls[-1] == pytest.approx(traj.t[-1]) and len(calls) == 8
    assert len(set(children)) == 1  # every frame's body was removed before the next
    assert np.abs(first - last).mean() > 0.5  # the body moved


def test_animate_planar_needs_limits_without_a_position(run, tmp_path):
    traj, _ = run
    with pytest.raises(PlotError, match="needs limits"):
        animate_planar(traj, lambda ax, t, x: [], tmp_path / "a.gif", position=None)


def test_runtime_parameters_reach_each_barrier(run):
    traj, barriers = run
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x", 4), ca.SX.sym("p", 1)
    shifted = SimpleNamespace(  # the parameterised-barrier contract: b = x_1 - p
        value_function=ca.Function("b", [t, x, p], [x[0] - p]), n_params=1, name="shifted"
    )
    fig = plot_trajectory(traj, [barriers[0], shifted], params=[None, [0.5]])
    line = lines_by_gid(fig.axes[2])["b:shifted"]
    np.testing.assert_allclose(line.get_ydata(), traj.x[:, 0] - 0.5, atol=1e-15)
