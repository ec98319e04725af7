"""``neuroplanner panda table|rearrange|towers|offcell|outcomes|demo``: the simulated Franka Panda's
tables, checks and demo (needs pybullet: ``pip install 'neuroplanner[sim]'``)."""

from __future__ import annotations

import argparse
import json

from neuroplanner.cli.flags import add_flags, build
from neuroplanner.errors import NeuroplannerError
from neuroplanner.evaluation.panda import PandaTableConfig
from neuroplanner.evaluation.panda_rearrange import PandaRearrangeConfig
from neuroplanner.evaluation.panda_towers import PandaTowersConfig

HELP = "the planners on a simulated Franka Panda (tables, checks, a demo GIF)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="panda_verb", required=True, metavar="SUBVERB")
    t = sub.add_parser("table", help="success of the model, expert, replanner on the Panda (swap)")
    add_flags(t, PandaTableConfig)
    t.add_argument("--json", action="store_true", help="print JSON")
    r = sub.add_parser("rearrange", help="the rearrangement task on the Panda (PandaRearrange-v0)")
    add_flags(r, PandaRearrangeConfig)
    r.add_argument("--json", action="store_true", help="print JSON")
    tw = sub.add_parser(
        "towers", help="the blocksworld planner's towers on the Panda (PandaStack-v0)"
    )
    add_flags(tw, PandaTowersConfig)
    tw.add_argument("--json", action="store_true", help="print JSON")
    oc = sub.add_parser("offcell", help="the rearrangement planner given a cube on no cell")
    oc.add_argument("--run", default="models/rearrange", help="rearrangement model")
    oc.add_argument("--cubes", default="2,4,8", help="comma list of N (default: 2,4,8)")
    oc.add_argument("--states", type=int, default=2000, help="states per N (default: 2000)")
    o = sub.add_parser("outcomes", help="outcome rates per primitive; where dropped cubes land")
    o.add_argument("--p", type=float, default=0.45, help="failure probability (default: 0.45)")
    o.add_argument("--episodes", type=int, default=200, help="episodes (default: 200)")
    d = sub.add_parser("demo", help="one captioned GIF from the simulator's camera")
    d.add_argument("--run", default="models/swap-memory", help="swap model")
    d.add_argument("--out", default="panda.gif", help="GIF to write (default: panda.gif)")
    d.add_argument("--p", type=float, default=0.2, help="failure probability (default: 0.2)")
    d.add_argument("--seed", type=int, default=10_000, help="episode seed (default: 10000)")


def run(a: argparse.Namespace) -> int:
    from neuroplanner.evaluation import panda, panda_rearrange

    if a.panda_verb in ("table", "rearrange", "towers", "outcomes") and a.episodes < 1:
        raise NeuroplannerError(f"--episodes must be at least 1, got {a.episodes}")
    if a.panda_verb == "table":
        cfg = build(PandaTableConfig, a)
        res = panda.panda_table(cfg)
        print(json.dumps(res["rows"], indent=2) if a.json else res["markdown"])
    elif a.panda_verb == "rearrange":
        res = panda_rearrange.rearrange_table(build(PandaRearrangeConfig, a), progress=True)
        print(json.dumps(res["rows"], indent=2) if a.json else res["markdown"])
    elif a.panda_verb == "towers":
        from neuroplanner.evaluation.panda_towers import towers_table

        res = towers_table(build(PandaTowersConfig, a), progress=True)
        print(json.dumps(res["rows"], indent=2) if a.json else res["markdown"])
        if res["gif"]:
            print(res["gif"])
    elif a.panda_verb == "offcell":
        try:
            cubes = tuple(int(x) for x in a.cubes.split(","))
        except ValueError:
            raise NeuroplannerError(f"--cubes {a.cubes!r} must look like 2,4,8") from None
        print(json.dumps(panda_rearrange.off_cell_check(a.run, cubes, a.states), indent=2))
    elif a.panda_verb == "outcomes":
        print(json.dumps(panda.outcome_stats(a.p, a.episodes), indent=2))
    else:
        print(panda.panda_demo(a.run, a.out, a.p, a.seed))
    return 0
