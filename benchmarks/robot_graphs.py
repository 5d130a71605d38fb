"""Graph sizes, build/compile times and C evaluation times of robot barriers (hocbf.robots).

    python -m benchmarks.robot_graphs [--n 2000] [--chains 2,4,7,10,14] [--compile-chains 2,7]
                                [--plot docs/img/robots_graph_size.png]

Part 1, the 7-DOF Panda of tests/robots/data: SX instruction counts of M, f/g, the
end-effector-vs-sphere HOCBF row (relative degree 2) and the energy-barrier feasibility
terms of QP (55), with and without CasADi's ``cse`` option; gcc time and the median C
evaluation time (hocbf.core.compiled.CompiledFunction, compile="jit", fresh cache); the
Coriolis matrix from the Newton-Euler term against Christoffel symbols; and the median
step of today's HOCBFFilter and FeasibilityGuaranteedFilter (their own compiled paths).

Part 2, simple spatial chains of n revolute joints generated in code: instruction counts
against n (and gcc time for --compile-chains). Needs the extra hocbf[urdf].
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

import hocbf
from hocbf.core.compiled import CompiledFunction
from hocbf.robots import Manipulator, Point, sphere_barriers

PANDA = Path(__file__).resolve().parents[3] / "tests" / "robots" / "data" / "panda7.urdf"
SPHERE = ((0.45, 0.0, 0.35), 0.1)


def chain_urdf(n: int) -> str:
    """n links of 0.3 m, joint axes alternating z, y (a spatial chain), 1 kg each."""
    links, joints = ['<link name="base"/>'], []
    for i in range(n):
        links.append(
            f'<link name="l{i}"><inertial><origin xyz="0 0 0.15" rpy="0 0 0"/>'
            f'<mass value="1.0"/><inertia ixx="0.0080" ixy="0" ixz="0" iyy="0.0080" '
            f'iyz="0" izz="0.0010"/></inertial></link>'
        )
        parent = "base" if i == 0 else f"l{i - 1}"
        z = 0.0 if i == 0 else 0.3
        axis = "0 0 1" if i % 2 == 0 else "0 1 0"
        joints.append(
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/>'
            f'<child link="l{i}"/><origin xyz="0 0 {z}" rpy="0 0 0"/><axis xyz="{axis}"/>'
            f'<limit lower="-3" upper="3" effort="50" velocity="2"/></joint>'
        )
    links.append('<link name="tip"/>')
    joints.append(
        f'<joint name="tipj" type="fixed"><parent link="l{n - 1}"/><child link="tip"/>'
        '<origin xyz="0 0 0.3" rpy="0 0 0"/></joint>'
    )
    return f'<robot name="chain{n}">' + "".join(links + joints) + "</robot>"


def with_cse(fn: ca.Function) -> ca.Function:
    ins = fn.sx_in()
    return ca.Function(fn.name() + "_cse", ins, fn.call(ins), {"cse": True})


def median_us(fn, n: int) -> float:
    times = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - t0
    return 1e6 * float(np.median(times))


def c_eval(fn: ca.Function, n: int) -> tuple[float, float]:
    """(gcc seconds, median C evaluation us) of fn through CompiledFunction(jit)."""
    t0 = time.perf_counter()
    cf = CompiledFunction(fn, compile="jit")
    build = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    for buf in cf.inputs:
        buf[:] = rng.uniform(-1, 1, buf.shape)
    return build, median_us(cf.evaluate, n)


def terms(robot: Manipulator):
    """(HOCBF row, EnergyBarrier by AD, by closed form, build s) for tip vs sphere."""
    tip = "panda_tcp" if "panda_tcp" in robot.frames else "tip"
    t0 = time.perf_counter()
    (h,) = sphere_barriers(robot, [Point(tip)], *SPHERE)
    row = hocbf.HOCBF(robot.system, h, [hocbf.Linear(10.0), hocbf.Linear(10.0)])
    energy = hocbf.EnergyBarrier(row, 2.0)
    closed = hocbf.EnergyBarrier(row, 2.0, closed_form=True)
    return row, energy, closed, time.perf_counter() - t0


def feasibility_fn(energy: hocbf.EnergyBarrier) -> ca.Function:
    """The per-step terms of QP (55): HOCBF row, b_F, L_f b_F, L_g b_F."""
    row, feas = energy.barrier, energy.feasibility
    ones = ca.DM.ones(row.relative_degree)
    a, c = (ca.substitute(e, row.delta, ones) for e in (row.a_expr, row.c_expr))
    return ca.Function(
        "qp55_terms",
        [row.system.x, feas.source.delta, feas.lower, feas.upper],
        [a, c, feas.b_F_expr, feas.Lf_b_F_expr, feas.Lg_b_F_expr],
    )


def panda_part(n: int) -> None:
    print("== 7-DOF Panda (tests/robots/data/panda7.urdf)")
    t0 = time.perf_counter()
    robot = Manipulator.from_urdf(PANDA)
    print(f"from_urdf: {time.perf_counter() - t0:.3f} s")
    s = robot.system
    row, energy, closed, build = terms(robot)
    print(f"HOCBF row + EnergyBarrier build: {build:.3f} s")
    fns = {
        "M(q)": ca.Function("M", [s.x], [s.M_expr]),
        "f, g": ca.Function("fg", [s.x], [s.f_expr, s.g_expr]),
        "HOCBF row (a, c)": row.constraint_function,
        "QP (55) terms": feasibility_fn(energy),
        "QP (55) closed form": feasibility_fn(closed),
    }
    print(
        f"{'function':<20}{'SX instr':>10}{'cse':>10}{'gcc s':>8}{'C us':>8}"
        f"{'gcc cse':>9}{'C cse':>8}"
    )
    for name, fn in fns.items():
        cse = with_cse(fn)
        line = f"{name:<20}{fn.n_instructions():>10}{cse.n_instructions():>10}"
        if name != "M(q)":
            g1, c1 = c_eval(fn, n)
            g2, c2 = c_eval(cse, n)
            line += f"{g1:>8.2f}{c1:>8.2f}{g2:>9.2f}{c2:>8.2f}"
        print(line)
    chris = Manipulator.from_urdf(PANDA, coriolis="christoffel")
    q, qd = s.q, s.qd
    for label, r in (("Newton-Euler 1/2 dc/dqd", robot), ("Christoffel", chris)):
        C = ca.Function("C", [r.system.x], [r.system.C_expr])
        print(f"C(q, qd) from {label}: {C.n_instructions()} instructions")
    x = robot.sample_states(1, seed=3)[0]
    diff = np.abs(robot.system.coriolis(x[:7], x[7:]) - chris.system.coriolis(x[:7], x[7:]))
    print(f"  max difference at a sample state: {diff.max():.1e}")
    del q, qd

    # Today's filters on their own compiled paths (the lead's new filter core will differ).
    rng = np.random.default_rng(1)
    states = [
        np.r_[
            rng.uniform(-0.3, 0.3, 7) + [0, -0.3, 0, -2.0, 0, 1.8, 0.8], rng.uniform(-0.3, 0.3, 7)
        ]
        for _ in range(max(n // 10, 50))
    ]
    for name, make in (
        ("HOCBFFilter", lambda: hocbf.HOCBFFilter(s, [row], robot.bounds, compile="jit")),
        (
            "FeasibilityGuaranteedFilter (QP 55, AD)",
            lambda: hocbf.FeasibilityGuaranteedFilter(s, energy, robot.bounds, compile="jit"),
        ),
        (
            "FeasibilityGuaranteedFilter (QP 55, closed form)",
            lambda: hocbf.FeasibilityGuaranteedFilter(s, closed, robot.bounds, compile="jit"),
        ),
    ):
        t0 = time.perf_counter()
        flt = make()
        setup = time.perf_counter() - t0
        u = [s.gravity_force(x[:7]) for x in states]
        times = []
        for x, g in zip(states, u, strict=True):
            t1 = time.perf_counter()
            flt.solve(0.0, x, g)
            times.append(time.perf_counter() - t1)
        print(
            f"{name}: setup incl. gcc {setup:.2f} s, step median "
            f"{1e6 * np.median(times):.1f} us over {len(times)} states"
        )


def chain_part(ns: list[int], compile_ns: list[int], n: int, plot: str | None) -> None:
    print("== chains (alternating z/y joint axes, generated in code)")
    print(
        f"{'n':>3}{'build s':>9}{'M':>8}{'f,g':>8}{'row':>8}{'row cse':>9}"
        f"{'QP55':>9}{'QP55 cse':>10}{'QP55 cf':>9}{'gcc row s':>10}{'C row us':>10}"
    )
    rows = []
    for k in ns:
        t0 = time.perf_counter()
        robot = Manipulator.from_urdf(chain_urdf(k))
        row, energy, closed, _ = terms(robot)
        build = time.perf_counter() - t0
        s = robot.system
        sizes = [
            ca.Function("M", [s.x], [s.M_expr]).n_instructions(),
            ca.Function("fg", [s.x], [s.f_expr, s.g_expr]).n_instructions(),
            row.constraint_function.n_instructions(),
            with_cse(row.constraint_function).n_instructions(),
        ]
        qp, qc = feasibility_fn(energy), feasibility_fn(closed)
        sizes += [qp.n_instructions(), with_cse(qp).n_instructions(), qc.n_instructions()]
        line = f"{k:>3}{build:>9.2f}" + "".join(
            f"{v:>{w}}" for v, w in zip(sizes, (8, 8, 8, 9, 9, 10, 9), strict=True)
        )
        if k in compile_ns:
            g, c = c_eval(with_cse(row.constraint_function), n)
            line += f"{g:>10.2f}{c:>10.2f}"
        print(line)
        rows.append((k, *sizes))
    if plot:
        import matplotlib.pyplot as plt

        arr = np.array(rows, dtype=float)
        fig, ax = plt.subplots(figsize=(5.5, 3.6))
        for j, label in (
            (1, "M(q)"),
            (2, "f, g"),
            (3, "HOCBF row"),
            (5, "QP (55) terms"),
            (6, "QP (55) terms, cse"),
            (7, "QP (55) terms, closed form"),
        ):
            ax.loglog(arr[:, 0], arr[:, j], "o-", label=label)
        ax.loglog(arr[:, 0], arr[-1, 3] * (arr[:, 0] / arr[-1, 0]) ** 2, "k:", label="~ n^2")
        ax.set_xticks(arr[:, 0], [str(int(v)) for v in arr[:, 0]])
        ax.minorticks_off()
        ax.set_xlabel("joints n")
        ax.set_ylabel("SX instructions")
        ax.set_title("Graph size of a revolute chain")
        ax.legend(fontsize=8)
        fig.tight_layout()
        Path(plot).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(plot, dpi=120)
        print(f"plot: {plot}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=2000, help="evaluations per median")
    parser.add_argument("--chains", default="2,3,4,5,7,10,14")
    parser.add_argument("--compile-chains", default="2,4,7,10,14")
    parser.add_argument("--plot", default=None, help="write the graph-size plot here")
    parser.add_argument("--skip-panda", action="store_true")
    args = parser.parse_args()
    # a fresh cache, so that gcc times are real compiles, not cache hits
    os.environ["HOCBF_CACHE_DIR"] = tempfile.mkdtemp(prefix="hocbf_robots_bench_")
    if not args.skip_panda:
        panda_part(args.n)
    ns = [int(v) for v in args.chains.split(",") if v]
    compile_ns = [int(v) for v in args.compile_chains.split(",") if v]
    chain_part(ns, compile_ns, args.n, args.plot)


if __name__ == "__main__":
    main()
