"""Exports of the stand-in step Functions, built once per test session.

Helpers live in export_standins.py: a module named conftest is shadowed by other test
folders' conftest.py when they are collected first."""

from __future__ import annotations

import pytest
from export_standins import arm_qp55, double_integrator

from hocbf.export import build, export_c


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
