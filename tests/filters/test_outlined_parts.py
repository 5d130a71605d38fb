"""The step's per-barrier parts (QPBuilder.outlined, filters/outline.py): N barriers of one
kind share one called Function, and the step's values are those of each barrier alone."""

import math
from contextlib import nullcontext

import numpy as np
import pytest

import hocbf
import hocbf.core.compiled
import hocbf.filters.step
from hocbf.models import disc_obstacle, double_integrator

BOX = hocbf.InputBounds([-2.0, -2.0], [2.0, 2.0])


def _discs(system, n):
    return [
        hocbf.HOCBF(
            system,
            disc_obstacle((3 * math.cos(a), 3 * math.sin(a) + 0.25), 0.2 + 0.01 * i),
            [hocbf.Linear(2.0), hocbf.Linear(3.0)],
            f"disc{i}",
        )
        for i, a in enumerate(2 * math.pi * np.arange(n) / n)
    ]


@pytest.mark.parametrize("make", [hocbf.HOCBFFilter, hocbf.FeasibilityGuaranteedFilter])
def test_step_size_does_not_grow_with_the_barriers(make):
    # one inlined function grew by ~900 SX instructions per disc (QP 20); shared parts
    # add only the per-barrier copies of the step's outputs
    system = double_integrator(2)
    small = make(system, _discs(system, 4), BOX, compile="vm").step
    large = make(system, _discs(system, 16), BOX, compile="vm").step
    parts = [f for f in large.parts if "lazy" not in f.name()]  # QP (20): + Remark 2's
    assert len(parts) <= 2 and len(large.parts) - len(parts) <= len(parts)
    per_barrier = (large.n_instructions - small.n_instructions) / 12
    assert per_barrier < 80


@pytest.mark.parametrize("make", [hocbf.HOCBFFilter, hocbf.FeasibilityGuaranteedFilter])
def test_shared_step_equals_each_barrier_alone(make):
    # the 12-disc step (one mapped Function) against 12 one-disc filters (each its own
    # Function with its literals): rows, bounds and every diagnostic, bitwise
    system = double_integrator(2)
    bars = _discs(system, 12)
    many = make(system, bars, BOX, compile="vm")
    ones = [make(system, [b], BOX, compile="vm") for b in bars]
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = np.r_[rng.uniform(-3.5, 3.5, 2), rng.uniform(-2, 2, 2)]
        u = rng.uniform(-2, 2, 2)
        qp = many.build_qp(0.0, x, u)
        info = many.solve(0.0, x, u).info
        for i, one in enumerate(ones):
            rows = slice(len(qp.c) // 12 * i, len(qp.c) // 12 * (i + 1))
            ref = one.build_qp(0.0, x, u)
            np.testing.assert_array_equal(qp.A[rows], ref.A)
            np.testing.assert_array_equal(qp.c[rows], ref.c)
            ref_info = one.solve(0.0, x, u).info
            for key in ("b", "b_F", "k_F", "k_F_rule", "delta", "psi"):
                if key in ref_info:
                    got = np.atleast_1d(info[key])
                    want = np.atleast_1d(ref_info[key])
                    np.testing.assert_array_equal(got[want.size * i : want.size * (i + 1)], want)


def _inlined_step(monkeypatch, make, system, bars, **options):
    """The step built as one function: no parts, Remark 2's search an if_else."""
    with monkeypatch.context() as m:
        m.setattr(hocbf.filters.step.QPBuilder, "outlined", lambda self, name: nullcontext())
        return make(system, bars, BOX, compile="vm", **options).step


def _step_inputs(step, rng, n_states):
    for _ in range(n_states):
        x = np.r_[rng.uniform(-3.5, 3.5, 2), rng.uniform(-4, 4, 2)]
        yield [0.0, x, rng.uniform(-2, 2, 2), *BOX.at(0.0), *BOX.rate(0.0),
               np.zeros(step.n_params), np.ones(len(step.settings))]  # fmt: skip


@pytest.mark.parametrize(
    "which, compile", [("function", "vm"), ("function", "jit"), ("native", "vm"), ("native", "jit")]
)
def test_lazy_remark2_step_equals_the_inlined_step(monkeypatch, which, compile):
    # Remark 2's search is a conditional call evaluated only where b_F <= tol; every
    # output of the step (QP data, flags, diagnostics) equals the one-function step's,
    # bitwise, on states where the search runs and where it does not; the SX step (the
    # VM's, the rollout's and the export's) and its MX form (the compiled driver's)
    system = double_integrator(2)
    bars = _discs(system, 6)
    make = hocbf.FeasibilityGuaranteedFilter
    ref = _inlined_step(monkeypatch, make, system, bars)
    step = make(system, bars, BOX, compile="vm").step
    assert not ref.parts and any("lazy" in f.name() for f in step.parts)
    assert step.n_instructions < ref.n_instructions
    fn = hocbf.core.compiled.CompiledFunction(getattr(step, which), compile)
    diag = step.diagnostics
    fired = quiet = 0
    for args in _step_inputs(step, np.random.default_rng(1), 200):
        want = ref.function.call(args)
        for buffer, value in zip(fn.inputs, args, strict=True):
            buffer[:] = np.ravel(value)
        fn.evaluate()
        for got, expected in zip(fn.outputs, want, strict=True):
            np.testing.assert_array_equal(got, np.ravel(np.asarray(expected, dtype=float), "F"))
        n_fired = int(np.sum(diag.decode(fn.outputs[8])["remark2"]))
        fired, quiet = fired + n_fired, quiet + (n_fired == 0)
    assert fired > 20 and quiet > 20


def test_lazy_remark2_robust_step_equals_the_inlined_step(monkeypatch):
    # the robust rows of a wall (b = 1 - x_0: L_g b_F has a structural zero) and discs
    # under a matched disturbance: the lazy term's values are the one-function step's
    system = double_integrator(2)
    wall = hocbf.HOCBF(system, lambda x: 1.0 - x[0], [hocbf.Linear(2.0), hocbf.Linear(3.0)],
                       "wall")  # fmt: skip
    bars = [wall, *_discs(system, 3)]
    options = {"disturbance": hocbf.Disturbance(np.array([0.6, 0.6]))}
    make = hocbf.FeasibilityGuaranteedFilter
    ref = _inlined_step(monkeypatch, make, system, bars, **options)
    step = make(system, bars, BOX, compile="vm", **options).step
    assert any("lazy" in f.name() for f in step.parts)
    fired = 0
    for args in _step_inputs(step, np.random.default_rng(2), 100):
        want, got = ref.function.call(args), step.function.call(args)
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(np.asarray(g, dtype=float), np.asarray(w, dtype=float))
        fired += int(np.sum(step.diagnostics.decode(np.ravel(np.asarray(got[8])))["remark2"]))
    assert fired > 10
