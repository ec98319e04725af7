"""The swap domain as PDDL (STRIPS with types), and a problem from any discrete state."""

from __future__ import annotations

from neuroplanner.world.domain import CUBE_NAMES, Domain, Pos, State

DOMAIN_PDDL = """(define (domain cubeswap)
  (:requirements :strips :typing)
  (:types cube cell)
  (:predicates (at ?c - cube ?p - cell) (holding ?c - cube) (handempty) (clear ?p - cell))
  (:action pick
    :parameters (?c - cube ?p - cell)
    :precondition (and (handempty) (at ?c ?p))
    :effect (and (holding ?c) (clear ?p) (not (at ?c ?p)) (not (handempty))))
  (:action place
    :parameters (?c - cube ?p - cell)
    :precondition (and (holding ?c) (clear ?p))
    :effect (and (at ?c ?p) (handempty) (not (holding ?c)) (not (clear ?p)))))
"""


def cell_name(p: Pos) -> str:
    return f"c{int(p[0])}_{int(p[1])}"


def problem_pddl(domain: Domain, state: State, goal: tuple[Pos, ...], name: str = "swap") -> str:
    """A problem: the objects, ``state`` as the initial facts, cube ``i`` at ``goal[i]``."""
    if domain.continuous:
        raise ValueError("PDDL export needs the discrete domain")
    n = len(state.positions)
    cubes = " ".join(CUBE_NAMES[:n])
    cells = " ".join(f"c{x}_{y}" for x in range(domain.grid) for y in range(domain.grid))
    init = sorted(f"({f})" for f in domain.facts(state))
    goals = [f"(at {CUBE_NAMES[i]} {cell_name(g)})" for i, g in enumerate(goal)] + ["(handempty)"]
    return (
        f"(define (problem {name}) (:domain cubeswap)\n"
        f"  (:objects {cubes} - cube {cells} - cell)\n"
        f"  (:init {' '.join(init)})\n"
        f"  (:goal (and {' '.join(goals)})))\n"
    )
