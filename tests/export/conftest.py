"""Exports of the stand-in step Functions, built once per test session."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from export_standins import arm_qp55, double_integrator

from hocbf.export import build, export_c

needs_cc = pytest.mark.skipif(
    shutil.which("make") is None or shutil.which("cc") is None, reason="needs make and cc"
)


def _built(standin, tmp_path_factory, name):
    export = export_c(standin.step, tmp_path_factory.mktemp(name), name, **standin.export_kwargs())
    build(export)
    return standin, export


@pytest.fixture(scope="session")
def di_export(tmp_path_factory):
    """(stand-in, built Export) of QP (13) on the double integrator."""
    return _built(double_integrator(), tmp_path_factory, "di_filter")


@pytest.fixture(scope="session")
def arm_export(tmp_path_factory):
    """(stand-in, built Export) of QP (55) on the paper's arm."""
    return _built(arm_qp55(), tmp_path_factory, "arm_filter")


def di_rows(n_rows: int, seed: int = 0) -> np.ndarray:
    """Driver rows [t, x (4), u_nom (2), p (3)] around the obstacle at (0.3, 0.2), r 0.5."""
    rng = np.random.default_rng(seed)
    p = np.array([0.3, 0.2, 0.5]) + 0.1 * rng.normal(size=(n_rows, 3))
    return np.column_stack(
        [
            rng.uniform(0, 5, n_rows),
            rng.normal(size=(n_rows, 4)),
            4 * rng.normal(size=(n_rows, 2)),
            p,
        ]
    )


def arm_rows(n_rows: int, seed: int = 0) -> np.ndarray:
    """Driver rows [t, x (6), u_nom (3)]: joint angles and rates near the case-1 path."""
    rng = np.random.default_rng(seed)
    q = rng.uniform([-0.2, -0.6, 0.0], [1.2, 0.6, 1.6], size=(n_rows, 3))
    qd = rng.normal(scale=1.0, size=(n_rows, 3))
    return np.column_stack([rng.uniform(0, 8, n_rows), q, qd, 4 * rng.normal(size=(n_rows, 3))])
