import pytest

from neuroplanner.baselines.pddl import DOMAIN_PDDL, problem_pddl
from neuroplanner.world.domain import Domain, State


def test_problem_export_names_every_fact() -> None:
    d = Domain(3)
    s = State(((0.0, 0.0), (2.0, 1.0)), None)
    text = problem_pddl(d, s, ((2.0, 1.0), (0.0, 0.0)))
    assert "(at A c0_0)" in text and "(clear c1_1)" in text and "(handempty)" in text
    assert "(:action pick" in DOMAIN_PDDL


def test_pyperplan_replanner_solves_a_swap_with_failures() -> None:
    pytest.importorskip("pyperplan")  # the PDDL export above does not need it
    from neuroplanner.baselines.replan import ReplanPolicy
    from neuroplanner.evaluation.closed_loop import run_episodes, swap_condition
    from neuroplanner.evaluation.policies import PerRow
    from neuroplanner.world.domain import FailureModel
    from neuroplanner.world.encoding import Encoding

    dom = Domain(4)
    rp = ReplanPolicy(dom)
    pol = PerRow(rp.name, rp.decide, rp.reset, Encoding(dom))
    recs = run_episodes(pol, swap_condition(FailureModel(0.3), 2, seed=1, budget=40, grid=4))
    assert all(r.success for r in recs)
    assert sum(r.failures for r in recs) > 0  # it did recover from failures
    assert [r.steps for r in recs] == [r.expert_steps for r in recs]  # as fast as the expert
