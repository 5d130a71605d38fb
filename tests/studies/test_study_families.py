"""Study families build their filters for one short run each."""

import pytest

from hocbf.paper.families import defaults, get_family


@pytest.mark.parametrize("family", ["arm", "point_mass"])
def test_study_filters_run_in_the_virtual_machine(family):
    # each rollout has new parameters: a C compile per filter would cost more than the run
    fam = get_family(family)
    scenario = fam.build(defaults(fam))
    assert scenario.compile == "vm"
    assert not scenario.safety_filter("no_feasibility_constraint").compiled
