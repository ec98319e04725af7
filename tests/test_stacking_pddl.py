"""PDDL in and out for the stacking world, and the regenerated IPC 2023 tasks."""

from __future__ import annotations

from pathlib import Path

import pytest

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.stacking import ipc2023
from neuroplanner.world.stacking.expert import expert_plan
from neuroplanner.world.stacking.pddl_io import plan_text, read_task, validate, write_plan
from neuroplanner.world.stacking.state import TABLE

IPC2000_DOMAIN = """(define (domain BLOCKS)
  (:requirements :strips)
  (:predicates (on ?x ?y) (ontable ?x) (clear ?x) (handempty) (holding ?x))
  (:action pick-up :parameters (?x)
    :precondition (and (clear ?x) (ontable ?x) (handempty))
    :effect (and (not (ontable ?x)) (not (clear ?x)) (not (handempty)) (holding ?x)))
  (:action put-down :parameters (?x)
    :precondition (holding ?x)
    :effect (and (not (holding ?x)) (clear ?x) (handempty) (ontable ?x)))
  (:action stack :parameters (?x ?y)
    :precondition (and (holding ?x) (clear ?y))
    :effect (and (not (holding ?x)) (not (clear ?y)) (clear ?x) (handempty) (on ?x ?y)))
  (:action unstack :parameters (?x ?y)
    :precondition (and (on ?x ?y) (clear ?x) (handempty))
    :effect (and (holding ?x) (clear ?y) (not (clear ?x)) (not (handempty)) (not (on ?x ?y)))))
"""
PARTIAL = """(define (problem p) (:domain BLOCKS)
  (:objects a b c d)
  (:init (clear c) (on c a) (ontable a) (clear b) (on b d) (ontable d) (handempty))
  (:goal (and (on a b) (on b c))))
"""


def write(tmp: Path, name: str, text: str) -> Path:
    p = tmp / name
    p.write_text(text)
    return p


def test_ipc_domain_task_round_trips_through_a_validated_plan(tmp_path: Path) -> None:
    dom = write(tmp_path, "domain.pddl", ipc2023.DOMAIN_TEXT)
    prob = write(tmp_path, "p.pddl", ipc2023.problem_text(6, 1, 1007, "x"))
    pt = read_task(dom, prob)
    assert pt.task.blocks == ("b1", "b2", "b3", "b4", "b5", "b6")
    plan = expert_plan(pt.task, pt.task.init)
    write_plan(tmp_path / "p.plan", pt, plan)
    text = (tmp_path / "p.plan").read_text()
    assert text.endswith(f"; cost = {len(plan)} (unit cost)\n")
    assert validate(dom, prob, text) is None


def test_validator_rejects_a_broken_plan(tmp_path: Path) -> None:
    dom = write(tmp_path, "domain.pddl", ipc2023.DOMAIN_TEXT)
    prob = write(tmp_path, "p.pddl", ipc2023.problem_text(5, 1, 1007, "x"))
    pt = read_task(dom, prob)
    plan = expert_plan(pt.task, pt.task.init)
    assert validate(dom, prob, plan_text(pt, plan[:-1])) is not None
    assert validate(dom, prob, plan_text(pt, plan[1:])) is not None


def test_partial_goal_in_ipc2000_spelling(tmp_path: Path) -> None:
    dom = write(tmp_path, "d.pddl", IPC2000_DOMAIN)
    prob = write(tmp_path, "p.pddl", PARTIAL)
    pt = read_task(dom, prob)
    a, b, c, d = range(4)
    assert pt.task.goal == (b, c, None, None)
    plan = expert_plan(pt.task, pt.task.init)
    text = plan_text(pt, plan)
    assert "(pick-up" in text or "(unstack" in text
    assert validate(dom, prob, text) is None
    assert pt.task.init.below[c] == a and pt.task.init.below[a] == TABLE


def test_other_domain_is_refused_in_one_line(tmp_path: Path) -> None:
    dom = write(tmp_path, "d.pddl", IPC2000_DOMAIN.replace("(:action stack", "(:action stack2"))
    prob = write(tmp_path, "p.pddl", PARTIAL)
    with pytest.raises(NeuroplannerError, match="not the 4-operator Blocksworld: no action stack"):
        read_task(dom, prob)
    with pytest.raises(NeuroplannerError, match="does not exist"):
        read_task(tmp_path / "none.pddl", prob)


def test_regenerated_tasks_match_the_published_hashes() -> None:
    hashes = ipc2023.reference()["sha256"]
    texts = ipc2023.generated_tasks()
    assert len(texts) == 175 and len(hashes) == 189  # 14 base cases are hand-written
    for name in ("testing/easy/p01.pddl", "testing/hard/p30.pddl", "training/easy/p15.pddl"):
        assert ipc2023.sha256(texts[name]) == hashes[name]  # type: ignore[index]
    assert ipc2023.best_known("testing/easy/p01.pddl") == 10


def test_generator_draws_other_sizes() -> None:
    text = ipc2023.problem_text(2000, 7, 123)
    assert text.count("(on-table") >= 2 and "b2000" in text
