"""The two-arm expert: greedy-parallel, from any state (no torch), and the makespan lower bound.

Each tick it decides both arms at once, empty hands first (so a holding arm knows which cells
the other is emptying), then holding hands, every choice avoiding what the other arm already
claimed this tick (so it never makes an arm–arm conflict):

- **Empty hand** — pick, best first, then cubes only this arm can serve, then lowest index:
  a handover out (a cube only this arm reaches whose goal only the other reaches, while a band
  cell is free: first, because the other arm's work waits on it); a misplaced cube this arm
  can carry to its goal, the goal free after this tick; a cycle member this arm can finish (it
  is parked, as in the one-arm expert); and when the band is full and a handover waits, a band
  cube taken off the band.
- **Holding** ``h`` — its goal free and in reach: place it there; its goal being emptied by the
  other arm this tick: wait; its goal out of reach: place it on a free band cell (the handover);
  else park it: the buffer, a free cell nobody's goal off the band, ..., never the goal of the
  head of ``h``'s own chain (that would close a cycle, as in the one-arm expert).

Two variants are the baselines: ``concurrent=False`` lets only one arm act per tick (one arm at
a time), and ``assign="nearest"`` gives every cube to the arm on whose side it stands (the
"nearest arm" rule) instead of to an arm that can carry it to its goal.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from neuroplanner.world.domain import Pos, State, Task
from neuroplanner.world.rearrange import chain_head, structure
from neuroplanner.world.twoarms.rules import (
    LEFT,
    RIGHT,
    WAIT,
    ArmAction,
    ArmFeedback,
    JointAction,
    Op,
    TwoArmDomain,
    TwoArmState,
    arm_feedback,
    arm_pick,
    arm_place,
    masked,
    solved,
)

Assign = Literal["reach", "nearest"]


@dataclass
class _Tick:
    """What is known while deciding one tick: the state, and the other arm's claims."""

    dom: TwoArmDomain
    task: Task
    state: TwoArmState
    assign: Assign
    feedback: ArmFeedback | None = None  # per arm, what the layer below rules out now
    occ: dict[Pos, int] = field(default_factory=dict)
    picked: set[int] = field(default_factory=set)  # cubes picked this tick
    targets: set[Pos] = field(default_factory=set)  # cells placed on this tick

    def __post_init__(self) -> None:
        self.occ = {(p[0], p[1]): i for i, p in enumerate(self.state.positions) if p is not None}
        self.goals = {(g[0], g[1]) for g in self.task.goal}
        view = State(self.state.positions, None)
        self.s = structure(self.dom.table, self.task, view)
        self.misplaced = set(self.s.misplaced)
        self.cyclic = set(self.s.in_cycles)

    def free_now(self, c: Pos) -> bool:
        return c not in self.occ and c not in self.targets

    def can_pick(self, arm: int, c: int) -> bool:
        """Not ruled out by ``arm``'s feedback."""
        return not masked(arm_feedback(self.feedback, arm), arm_pick(c))

    def can_place(self, arm: int, c: Pos) -> bool:
        """Free now and not ruled out by ``arm``'s feedback."""
        return self.free_now(c) and not masked(arm_feedback(self.feedback, arm), arm_place(*c))

    def free_next(self, c: Pos) -> bool:
        """Free after this tick: empty now or its cube picked this tick, and nobody places."""
        j = self.occ.get(c)
        return (j is None or j in self.picked) and c not in self.targets

    def goal(self, c: int) -> Pos:
        g = self.task.goal[c]
        return (g[0], g[1])

    def pos(self, c: int) -> Pos:
        p = self.state.positions[c]
        assert p is not None
        return (p[0], p[1])

    def needs_handover(self, c: int) -> bool:
        """No single arm reaches both where ``c`` is and its goal."""
        p, g = self.pos(c), self.goal(c)
        return not any(self.dom.reaches(a, p) and self.dom.reaches(a, g) for a in (LEFT, RIGHT))

    def owner(self, c: int) -> int | None:
        """The nearest-arm rule's arm for cube ``c`` (None in reach mode: any able arm)."""
        if self.assign == "reach":
            return None
        p = self.pos(c)
        a = self.dom.nearest_arm(p)
        if self.dom.in_band(p) and not self.dom.reaches(a, self.goal(c)):
            return 1 - a  # a cube handed over belongs to the arm that can finish it
        return a

    def band_free(self) -> bool:
        return any(self.free_now(c) for c in self.dom.band_cells())


def _pick_class(t: _Tick, arm: int, c: int) -> int | None:
    """The class (0 best) of ``arm`` picking cube ``c`` now, None if it should not."""
    dom, p, g = t.dom, t.pos(c), t.goal(c)
    if not dom.reaches(arm, p) or c in t.picked or c not in t.misplaced:
        return None
    if not t.can_pick(arm, c):
        return None
    owner = t.owner(c)
    if owner is not None and owner != arm:
        return None
    can_finish = dom.reaches(arm, g)
    if not can_finish:
        other_can = dom.reaches(1 - arm, p) and dom.reaches(1 - arm, g)
        if owner is None and other_can:
            return None  # the other arm carries it in one move
        if dom.in_band(p) and owner is None:
            return None  # already handed over: the other arm finishes it
        return 1 if t.band_free() else None
    if t.free_next(g):
        return 0
    if c in t.cyclic:
        return 2
    return None


_RANK = {1: 0, 0: 1, 2: 2}  # handovers out first: the other arm's work waits on them


def _exclusive(t: _Tick, arm: int, c: int) -> bool:
    """Whether only ``arm`` can do this pick's move (the other cannot reach the cube or goal)."""
    other = 1 - arm
    return not (t.dom.reaches(other, t.pos(c)) and t.dom.reaches(other, t.goal(c)))


def _choose_pick(t: _Tick, arm: int) -> ArmAction:
    best: tuple[int, int, int] | None = None
    for c in range(len(t.state.positions)):
        if t.state.positions[c] is None:
            continue
        k = _pick_class(t, arm, c)
        if k is not None:
            key = (_RANK[k], 0 if _exclusive(t, arm, c) else 1, c)
            best = key if best is None or key < best else best
    if best is not None:
        return arm_pick(best[2])
    return _clear_band(t, arm)


def _clear_band(t: _Tick, arm: int) -> ArmAction:
    """Class 3: a handover waits for a full band; take a band cube that this arm can finish
    (or one already on its goal) off the band, if the arm has a free cell off the band."""
    dom = t.dom
    if t.band_free() or not any(
        t.free_now(c) and dom.reaches(arm, c) and not dom.in_band(c) for c in dom.cells()
    ):
        return WAIT
    n = len(t.state.positions)
    waiting = any(
        t.state.positions[c] is not None and c in t.misplaced and t.needs_handover(c)
        for c in range(n)
    ) or any(h is not None and not dom.reaches(a, t.goal(h)) for a, h in enumerate(t.state.held))
    if not waiting:
        return WAIT
    band = [
        c
        for cell in dom.band_cells()
        if (c := t.occ.get(cell)) is not None
        and c not in t.picked
        and t.can_pick(arm, c)
        and (c not in t.misplaced or dom.reaches(arm, t.goal(c)))
    ]
    band.sort(key=lambda c: (c not in t.misplaced, c))
    return arm_pick(band[0]) if band else WAIT


def _park_cells(t: _Tick, arm: int, h: int) -> list[Pos]:
    """Where ``arm`` may put ``h`` down to wait, best first (the one-arm expert's parking
    order, restricted to the arm's reach, band cells last among non-goals)."""
    dom = t.dom
    mine = [c for c in dom.cells() if dom.reaches(arm, c) and t.can_place(arm, c)]
    buf = (t.task.temp[0], t.task.temp[1])
    head = chain_head(dom.table, t.task, State(t.state.positions, None), h)
    head_goal = t.goal(head) if head is not None else None
    first = [c for c in mine if c == buf]
    off_band = [c for c in mine if c != buf and c not in t.goals and not dom.in_band(c)]
    on_band = [c for c in mine if c != buf and c not in t.goals and dom.in_band(c)]
    goals = [c for c in mine if c in t.goals and c != head_goal and c != t.goal(h)]
    return first + off_band + on_band + goals


def _handover_cells(t: _Tick, arm: int, h: int) -> list[Pos]:
    """Free band cells for a handover: nobody's goal first, then goals (not the chain head's)."""
    band = [c for c in t.dom.band_cells() if t.can_place(arm, c)]
    head = chain_head(t.dom.table, t.task, State(t.state.positions, None), h)
    head_goal = t.goal(head) if head is not None else None
    return [c for c in band if c not in t.goals] + [
        c for c in band if c in t.goals and c != head_goal
    ]


def _choose_place(t: _Tick, arm: int, concurrent: bool) -> ArmAction:
    h = t.state.held[arm]
    assert h is not None
    g, dom = t.goal(h), t.dom
    if dom.reaches(arm, g):
        if t.can_place(arm, g) and t.feedback is not None and _beside_a_grasp(t, g):
            return WAIT  # a hand is on the table there this tick (physical worlds only)
        if t.can_place(arm, g):
            return arm_place(*g)
        if concurrent and t.occ.get(g) in t.picked:
            return WAIT  # the other arm empties the goal this tick
        cells = _park_cells(t, arm, h)
        return arm_place(*cells[0]) if cells else WAIT
    cells = _handover_cells(t, arm, h)
    if cells:
        return arm_place(*cells[0])
    if concurrent and any(t.occ.get(c) in t.picked for c in dom.band_cells()):
        return WAIT  # a band cell is emptied this tick
    other = t.state.held[1 - arm]
    if other is None or dom.reaches(1 - arm, t.goal(other)):
        return WAIT  # the other arm clears the band next
    cells = [c for c in _park_cells(t, arm, h) if not dom.in_band(c)]
    return arm_place(*cells[0]) if cells and arm == LEFT else WAIT


def _beside_a_grasp(t: _Tick, c: Pos) -> bool:
    """Whether the other arm grasps a cube on a cell next to ``c`` this tick (a cube set down
    there could be in the way of its fingers, when the two motions run one after the other)."""
    return any(max(abs(t.pos(j)[0] - c[0]), abs(t.pos(j)[1] - c[1])) <= 1 for j in t.picked)


def _claim(t: _Tick, a: ArmAction) -> None:
    if a.kind is Op.PICK:
        assert a.cube is not None
        t.picked.add(a.cube)
    elif a.kind is Op.PLACE:
        assert a.target is not None
        t.targets.add(a.target)


def expert_joint(
    dom: TwoArmDomain,
    task: Task,
    state: TwoArmState,
    *,
    concurrent: bool = True,
    assign: Assign = "reach",
    feedback: ArmFeedback | None = None,
) -> JointAction:
    """The expert's joint action (left, right) in ``state``; both Wait when solved.
    ``feedback`` (per arm, the layer below's :class:`~neuroplanner.world.feedback.Feedback`):
    no pick of a cube, no place on a cell that it rules out for that arm."""
    if solved(task, state):
        return (WAIT, WAIT)
    if not concurrent:
        return _one_at_a_time(dom, task, state, assign, feedback)
    t = _Tick(dom, task, state, assign, feedback)
    empty = [a for a in (LEFT, RIGHT) if state.held[a] is None]
    if len(empty) == 2:  # the arm with fewer useful picks chooses first
        empty.sort(key=lambda a: _n_options(t, a))
    out: dict[int, ArmAction] = {}
    for arm in empty:
        out[arm] = _choose_pick(t, arm)
        _claim(t, out[arm])
    for arm in (LEFT, RIGHT):
        if state.held[arm] is not None:
            out[arm] = _choose_place(t, arm, concurrent)
            _claim(t, out[arm])
    if out[LEFT].kind is Op.WAIT and out[RIGHT].kind is Op.WAIT and state.hands_empty:
        out = _unstick(t)
    return (out[LEFT], out[RIGHT])


def _n_options(t: _Tick, arm: int) -> int:
    return sum(
        1
        for c in range(len(t.state.positions))
        if t.state.positions[c] is not None and _pick_class(t, arm, c) in (0, 1)
    )


def _unstick(t: _Tick) -> dict[int, ArmAction]:
    """Nothing useful found (a crowded table): the first empty arm that reaches a misplaced
    cube picks it (it is then parked or placed); else, where the feedback rules out the grasp
    of a misplaced cube, a neighbour in the way of the hand is picked (and parked)."""
    empty = [a for a in (LEFT, RIGHT) if t.state.held[a] is None]
    for arm in empty:
        for c in sorted(t.misplaced):
            p = t.state.positions[c]
            if p is not None and t.dom.reaches(arm, p) and t.can_pick(arm, c):
                return {arm: arm_pick(c), 1 - arm: WAIT}
    for arm in empty:
        for c in sorted(t.misplaced):
            p = t.state.positions[c]
            if p is None or not t.dom.reaches(arm, p):
                continue
            for j in _neighbours(t, t.pos(c)):
                q = t.state.positions[j]
                if q is not None and t.dom.reaches(arm, q) and t.can_pick(arm, j):
                    return {arm: arm_pick(j), 1 - arm: WAIT}
    return {LEFT: WAIT, RIGHT: WAIT}


def _neighbours(t: _Tick, p: Pos) -> list[int]:
    """The cubes on the cells around ``p`` (the eight), nearest first."""
    near = [
        ((dx * dx + dy * dy), j)
        for dx in (-1, 0, 1)
        for dy in (-1, 0, 1)
        if (dx, dy) != (0, 0) and (j := t.occ.get((p[0] + dx, p[1] + dy))) is not None
    ]
    return [j for _, j in sorted(near)]


def _one_at_a_time(
    dom: TwoArmDomain,
    task: Task,
    state: TwoArmState,
    assign: Assign,
    feedback: ArmFeedback | None = None,
) -> JointAction:
    """Only one arm acts: each arm's choice as if the other stood still; a holding arm that
    can move goes first, else the empty arm with the better pick, else the left arm."""
    choice: list[tuple[tuple[int, int, int], int, ArmAction]] = []
    for arm in (LEFT, RIGHT):
        t = _Tick(dom, task, state, assign, feedback)
        if state.held[arm] is not None:
            a = _choose_place(t, arm, concurrent=False)
            rank = 0
        else:
            a = _choose_pick(t, arm)
            k = _pick_class(t, arm, a.cube) if a.cube is not None else None
            rank = 1 + (3 if k is None else k)
        if a.kind is not Op.WAIT:
            choice.append(((rank, arm, 0), arm, a))
    if not choice:
        out = _unstick(_Tick(dom, task, state, assign, feedback))
        return (out[LEFT], out[RIGHT])
    _, arm, a = min(choice, key=lambda c: c[0])
    return (a, WAIT) if arm == LEFT else (WAIT, a)


# --- the makespan lower bound -----------------------------------------------------------------
def makespan_lower_bound(dom: TwoArmDomain, task: Task, state: TwoArmState) -> int:
    """Ticks any plan needs from ``state`` without failures, at least.

    The maximum of: the slowest single cube (2 ticks for pick and place, 4 through the band; a
    held cube 1 or 3); half the total primitives (two per move, one extra move per cycle that
    no handover breaks, as in the one-arm bound); and each arm's forced primitives (a pick and
    a place of every cube only it reaches or whose goal only it reaches, its halves of the
    handovers, the place of the cube it holds).
    """
    if solved(task, state):
        return 0
    s = structure(dom.table, task, State(state.positions, None))
    slowest, total = 0, 0
    forced = [0, 0]
    holder = {h: a for a, h in enumerate(state.held) if h is not None}
    handover: set[int] = set()
    for c in s.misplaced:
        g = task.goal[c]
        reach_g = dom.arms_reaching(g)
        if c in holder:
            a = holder[c]
            if dom.reaches(a, g):
                slowest, total = max(slowest, 1), total + 1
                forced[a] += 1
            else:  # place on the band, the other arm picks and places it
                slowest, total = max(slowest, 3), total + 3
                forced[a] += 1
                forced[1 - a] += 2
            continue
        p = state.positions[c]
        assert p is not None
        reach_p = dom.arms_reaching(p)
        if not set(reach_p) & set(reach_g):
            handover.add(c)
            slowest, total = max(slowest, 4), total + 4
            forced[reach_p[0]] += 2
            forced[reach_g[0]] += 2
            continue
        slowest, total = max(slowest, 2), total + 2
        # an arm that alone reaches the cube picks it and so places it; one that alone
        # reaches the goal places it and so picked it: a pick and a place either way
        for a in {*(reach_p if len(reach_p) == 1 else ()), *(reach_g if len(reach_g) == 1 else ())}:
            forced[a] += 2
    total += 2 * sum(1 for cyc in s.cycles if not set(cyc) & handover)
    return max(slowest, (total + 1) // 2, *forced)
