"""Interpenetration on the Panda: every simulator step of whole episodes probed
(``neuroplanner.evaluation.panda_contact``; the README's row is ``neuroplanner reproduce
panda-contact``). Target: at most 3 mm.
Run: ``python bench/bench_panda_contact.py [--cubes 4 --p 0.45 --episodes 10 --legacy]``.
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

from neuroplanner.evaluation.panda_contact import ContactConfig, contact_table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cubes", type=int, default=4)
    ap.add_argument("--p", type=float, default=0.45)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=30_000)
    ap.add_argument("--legacy", action="store_true", help="also the earlier contact settings")
    a = ap.parse_args()
    res = contact_table(ContactConfig(a.cubes, a.p, a.episodes, a.seed, a.legacy))
    print(json.dumps(res["rows"], indent=2))


if __name__ == "__main__":
    main()
