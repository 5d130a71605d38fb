"""Stress sweeps: cells set the right scenario fields, runs are deterministic and match a
direct run, the CSV/CLI/maps are written, bad names are clear errors."""

from __future__ import annotations

import csv
import dataclasses
import io
import math

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from hocbf.cli import main  # noqa: E402
from hocbf.errors import PlotError  # noqa: E402
from hocbf.paper.figures.stress import STRESS_METRICS, map_methods, plot_stress_map  # noqa: E402
from hocbf.paper.scenarios import get_scenario, run  # noqa: E402
from hocbf.paper.scenarios.arm import METHODS  # noqa: E402
from hocbf.paper.stress import (  # noqa: E402
    SWEEPS,
    check_methods,
    crossing_line,
    energy_barrier_at_start,
    get_sweep,
    run_sweep,
)
from hocbf.paper.stress_report import (  # noqa: E402
    CSV_COLUMNS,
    CellResult,
    StressResult,
    summary_markdown,
    write_csv,
)
from hocbf.plotting import save  # noqa: E402

HORIZON = 0.4  # s: long enough for certified-infeasible QPs at q1'(0) = 2 rad/s
TEST_METHODS = ("proposed", "no_feasibility_constraint", "unfiltered")


def _deterministic(cell: CellResult) -> dict:
    fields = dataclasses.asdict(cell)
    fields.pop("wall_s")
    return fields


@pytest.fixture(scope="module")
def serial() -> StressResult:
    return run_sweep("speed_bound", 2, TEST_METHODS, workers=1, duration=HORIZON, stream=None)


@pytest.fixture(scope="module")
def parallel() -> StressResult:
    return run_sweep("speed_bound", 2, TEST_METHODS, workers=2, duration=HORIZON, stream=None)


# --- sweep definitions ---------------------------------------------------------------------


def test_speed_bound_cell_sets_initial_speed_torque_bound_and_horizon():
    sc = get_sweep("speed_bound").scenario(1.5, 2.0, duration=0.7)
    assert sc.qd0 == (1.5, 0.0, 0.0)
    assert sc.u_max == 2.0
    assert sc.duration == 0.7
    assert sc.barriers == get_scenario("case1").barriers  # the paper's obstacle 1


def test_obstacle_line_crosses_the_reference_path_at_right_angles():
    """Moving the centre by +-s along the line changes its distance to the path by +-s
    around the paper centre's own distance (0.0126 m): the line is normal to the path."""
    case1 = get_scenario("case1")
    ref = case1.reference()
    path = np.array([case1.arm.end_effector(q) for q in ref.path(np.linspace(0, 6, 6001))])
    sweep = get_sweep("obstacle")

    def distance(offset: float) -> float:
        c = np.asarray(sweep.scenario(offset, 0.1).obstacles[0].center)
        return float(np.min(np.linalg.norm(path - c, axis=1)))

    d0 = distance(0.0)
    assert d0 == pytest.approx(0.0126, abs=5e-4)
    assert sorted([distance(0.1), distance(-0.1)]) == pytest.approx([0.1 - d0, 0.1 + d0], abs=2e-3)
    point, normal = crossing_line()
    assert np.linalg.norm(normal) == pytest.approx(1.0)
    assert np.linalg.norm(np.add(point, normal)) > np.linalg.norm(point)  # away from base


def test_obstacle_cell_moves_and_resizes_only_the_obstacle():
    base = get_sweep("obstacle").base
    sc = get_sweep("obstacle").scenario(0.2, 0.15)
    (p,) = sc.barriers
    assert p.obstacle.radius == 0.15
    moved = np.subtract(p.obstacle.center, base.barriers[0].obstacle.center)
    assert np.linalg.norm(moved) == pytest.approx(0.2)
    assert dataclasses.replace(p, obstacle=base.barriers[0].obstacle) == base.barriers[0]
    assert (sc.u_max, sc.qd0) == (base.u_max, base.qd0)


def test_energy_barrier_at_start_matches_the_closed_form():
    """b_D(x0) = -1/2 M11(q0) w^2 + alpha_e b(q0), with M11(0.05, 0, 0) = 4.608 (PAPER-NOTES)."""
    at_rest = get_sweep("speed_bound").scenario(0.0, 1.0)
    moving = get_sweep("speed_bound").scenario(1.0, 1.0)
    b0 = energy_barrier_at_start(at_rest)  # alpha_e = 1: b(q0) itself
    ee0 = at_rest.arm.end_effector(at_rest.x0[:3])
    assert b0 == pytest.approx(np.sum((ee0 - (-1.0, 2.0)) ** 2) - 0.1**2)
    assert energy_barrier_at_start(moving) == pytest.approx(b0 - 0.5 * 4.608, abs=1e-3)


# --- running ------------------------------------------------------------------------------


def test_default_methods_are_read_from_METHODS():
    assert check_methods(None) == tuple(METHODS)


def test_one_and_two_workers_give_identical_cells(serial, parallel):
    assert len(serial.cells) == 4 * len(TEST_METHODS)
    assert [_deterministic(c) for c in serial.cells] == [_deterministic(c) for c in parallel.cells]


def test_the_test_grid_has_certified_infeasible_qps(serial):
    """Otherwise the consistency checks below would compare zeros."""
    assert any(c.infeasible_steps > 0 for c in serial.cells)


def test_a_cell_matches_a_direct_run(serial):
    cell = max(
        (c for c in serial.cells if c.method == "no_feasibility_constraint"),
        key=lambda c: c.infeasible_steps,
    )
    res = run(get_sweep("speed_bound").scenario(cell.x, cell.y, HORIZON), cell.method)
    assert cell.infeasible_steps == int(res.infeasible.sum()) > 0
    assert cell.n_steps == res.trajectory.n_steps == round(HORIZON / 1e-3)
    assert cell.infeasible_fraction == pytest.approx(res.infeasible.mean())
    assert cell.min_b == min(res.metrics["min_b"])
    assert cell.min_b <= res.b.min()  # between-sample points can only lower it
    assert cell.max_abs_u == pytest.approx(np.abs(res.trajectory.u).max())
    assert cell.remark2_steps == res.metrics["remark2_steps"]


def test_min_clearance_is_the_distance_to_the_disc(serial):
    for cell in serial.cells:
        r = 0.1
        assert cell.min_clearance == pytest.approx(math.sqrt(cell.min_b + r**2) - r)


def test_no_qp_method_has_no_infeasible_fraction(serial):
    unfiltered = [c for c in serial.cells if c.method == "unfiltered"]
    assert all(math.isnan(c.infeasible_fraction) for c in unfiltered)


def test_progress_is_the_study_progress_bar():
    stream = io.StringIO()
    run_sweep("obstacle", 2, ["unfiltered"], workers=1, duration=0.05, stream=stream)
    lines = stream.getvalue().strip().splitlines()
    assert lines[0].startswith("study stress_obstacle: 4 rollouts x 1 methods = 4")
    assert "4/4" in lines[-2] and "rollouts/s" in lines[-2] and "ETA" in lines[-2]


def test_a_sweep_is_a_study_that_a_rerun_resumes(tmp_path):
    """The database holds every cell; the same call again runs nothing and gives the
    same cells, read back from it."""
    args = ("obstacle", 2, ["proposed", "unfiltered"])
    first = run_sweep(*args, workers=1, duration=0.05, stream=None, db_dir=tmp_path)
    (db,) = tmp_path.glob("stress_obstacle-*.sqlite")
    stream = io.StringIO()
    again = run_sweep(*args, workers=1, duration=0.05, stream=stream, db_dir=tmp_path)
    assert "8 already in" in stream.getvalue() and "0 to run" in stream.getvalue()
    assert [_deterministic(c) for c in again.cells] == [_deterministic(c) for c in first.cells]
    assert [c.wall_s for c in again.cells] == [c.wall_s for c in first.cells]  # not re-run
    assert [c.method for c in first.cells[:2]] == ["proposed", "unfiltered"]  # given order
    assert db.stat().st_size > 0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"sweep": "speed"}, "valid sweeps: ['obstacle', 'speed_bound']"),
        ({"methods": ["proposed", "magic"]}, "valid methods"),
        ({"methods": []}, "no methods given"),
        ({"grid": 1}, "grid must be an integer >= 2"),
        ({"workers": 0}, "workers must be an integer >= 1"),
        ({"duration": -1.0}, "duration must be a finite horizon > 0"),
    ],
)
def test_bad_arguments_are_clear_errors(kwargs, message):
    args = {"sweep": "obstacle", "grid": 2, "duration": 0.01, "stream": None, **kwargs}
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        run_sweep(**args)


# --- outputs ------------------------------------------------------------------------------


def test_csv_has_one_row_per_cell_and_method(serial, tmp_path):
    path = write_csv(serial, tmp_path / "s.csv")
    with path.open() as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
    assert tuple(reader.fieldnames) == CSV_COLUMNS
    assert len(rows) == 4 * len(TEST_METHODS)
    for row, cell in zip(rows, serial.cells, strict=True):
        assert (row["x_name"], row["y_name"], row["method"]) == ("qd1_0", "u_max", cell.method)
        assert (float(row["x"]), float(row["y"])) == (cell.x, cell.y)
        assert float(row["min_b"]) == cell.min_b
        if cell.method == "unfiltered":
            assert row["infeasible_fraction"] == row["infeasible_steps"] == ""
        else:
            assert int(row["infeasible_steps"]) == cell.infeasible_steps
            assert float(row["infeasible_fraction"]) == cell.infeasible_fraction
    assert {(r["x"], r["y"]) for r in rows} == {
        (str(x), str(y)) for x in serial.x_values for y in serial.y_values
    }


def test_summary_counts_infeasible_and_unsafe_cells(serial):
    text = summary_markdown(serial)
    n_bad = sum(c.infeasible_steps > 0 for c in serial.cells if c.method == "proposed")
    assert f"| proposed | {n_bad} / 4 |" in text
    assert "| unfiltered | no QP | no QP |" in text


def test_cli_writes_csv_maps_and_summary(tmp_path):
    argv = ["stress", "--out", str(tmp_path), "--sweep", "obstacle", "--grid", "2"]
    argv += ["--duration", "0.2", "--workers", "1", "--methods", "proposed", "unfiltered"]
    assert main(argv) == 0
    for metric in STRESS_METRICS:
        assert (tmp_path / f"stress_obstacle_{metric}.png").stat().st_size > 0
    with (tmp_path / "stress_obstacle.csv").open() as fh:
        assert len(list(csv.DictReader(fh))) == 4 * 2
    assert "## Sweep `obstacle`" in (tmp_path / "stress_summary.md").read_text()


@pytest.mark.parametrize(
    ("extra", "message"),
    [(["--sweep", "nope"], "valid sweeps"), (["--methods", "nope"], "valid methods")],
)
def test_cli_bad_names_exit_2_listing_valid_ones(tmp_path, capsys, extra, message):
    assert main(["stress", "--out", str(tmp_path), "--grid", "2", *extra]) == 2
    assert message in capsys.readouterr().err


# --- maps ---------------------------------------------------------------------------------


def _synthetic() -> StressResult:
    """2 x 3 cells, two methods; known unsafe and infeasible cells."""
    xs, ys = np.array([0.0, 1.0]), np.array([1.0, 2.0, 3.0])
    cells = []
    for iy, y in enumerate(ys):
        for ix, x in enumerate(xs):
            for method in ("proposed", "unfiltered"):
                qp = method == "proposed"
                cells.append(
                    CellResult(
                        ix, iy, x, y, method,
                        infeasible_steps=(10 * ix * iy) if qp else 0,
                        n_steps=100,
                        min_b=(0.05 - 0.1 * ix * (iy == 2)) if qp else 0.02 - 0.03 * iy,
                        min_clearance=0.0,
                        b_D0=0.5 - x,
                        remark2_steps=0,
                        max_abs_u=1.0,
                        rms_tracking_error=0.0,
                        wall_s=0.0,
                    )
                )  # fmt: skip
    return StressResult(SWEEPS["speed_bound"], 1.0, xs, ys, ("proposed", "unfiltered"),
                        tuple(cells), 0.0)  # fmt: skip


def _gid(fig: Figure, gid: str):
    return [a for ax in fig.axes for a in ax.get_children() if a.get_gid() == gid]


def test_min_b_map_marks_unsafe_and_infeasible_cells(tmp_path):
    result = _synthetic()
    fig = plot_stress_map(result, "min_b")
    (unsafe_p,) = _gid(fig, "unsafe:proposed")
    (unsafe_u,) = _gid(fig, "unsafe:unfiltered")
    (bad_p,) = _gid(fig, "infeasible:proposed")
    assert len(unsafe_p.get_offsets()) == 1  # (x = 1, y = 3)
    assert len(unsafe_u.get_offsets()) == 2 * 2  # rows y = 2, 3
    assert len(bad_p.get_offsets()) == 2  # ix = 1, iy = 1 and 2
    assert not _gid(fig, "infeasible:unfiltered")
    assert len(_gid(fig, "start_outside")) == 2  # b_D0 changes sign between x = 0 and 1
    (mesh,) = _gid(fig, "map:proposed")
    assert mesh.norm.vcenter == 0.0 and mesh.norm.vmin == pytest.approx(-0.05)
    assert save(fig, tmp_path / "min_b.png").stat().st_size > 0


def test_infeasible_map_leaves_out_methods_without_qp(serial, tmp_path):
    assert map_methods(serial, "infeasible_fraction") == ["proposed", "no_feasibility_constraint"]
    fig = plot_stress_map(serial, "infeasible_fraction")
    meshes = [a.get_gid() for ax in fig.axes for a in ax.get_children()]
    assert [g for g in meshes if g and g.startswith("map:")] == [
        "map:proposed",
        "map:no_feasibility_constraint",
    ]
    assert save(fig, tmp_path / "inf.png").stat().st_size > 0


def test_bad_metric_or_axes_are_plot_errors():
    result = _synthetic()
    with pytest.raises(PlotError, match="valid"):
        plot_stress_map(result, "max_b")
    fig, ax = plt.subplots()
    with pytest.raises(PlotError, match="needs 2 matplotlib Axes"):
        plot_stress_map(result, "min_b", axes=[ax])
    plt.close(fig)
