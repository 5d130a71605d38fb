"""Fixtures shared by the study tests."""

import importlib
import sys

import pytest
import user_family_cases  # noqa: F401  (puts examples/ on sys.path)

from hocbf.studies import family_names, unregister_family


@pytest.fixture
def unicycle():
    """The example's unicycle family, registered by its own module for this test only
    (so its workers import that module) and forgotten afterwards."""
    if "unicycle_family" in sys.modules and "unicycle" not in family_names():
        importlib.reload(sys.modules["unicycle_family"])  # registers it again
    else:
        importlib.import_module("unicycle_family")
    yield
    unregister_family("unicycle")
