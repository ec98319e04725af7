"""The peers of the IPC 2023 Blocksworld table on the 90 test tasks, under stated limits.

    PYTHONPATH=src OMP_NUM_THREADS=1 nice -n 10 python bench/bench_ipc2023_peers.py \\
        --peers lama,gbfs-ff --out docs/ipc2023-peers.json
    PYTHONPATH=src OMP_NUM_THREADS=1 nice -n 10 python bench/bench_ipc2023_peers.py \\
        --peers wl-gbfs --merge --out docs/ipc2023-peers.json   # one peer again, the rest kept
    python bench/bench_ipc2023_peers.py --join A.json B.json ... --out docs/ipc2023-peers.json

Limits: ``PeerConfig`` (LAMA 20 s, pyperplan GBFS h_FF 10 s, wl-gbfs 10 s of CPU, 8 GiB per
task) unless ``--limits`` says otherwise. The result so far is kept beside ``--out``
(``*.PEERS.partial.json``) after every task, and a run started again goes on from it. Writes
the per-task JSON at ``--out`` (with the commit, date, CPU and load) and prints the table;
``neuroplanner reproduce ipc2023-blocksworld`` takes the kept file back instead of running the
peers again when its limits are the ones asked for.
"""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import replace
from pathlib import Path

from neuroplanner.experiments.ipc2023_peers import (
    PeerConfig,
    concat,
    markdown,
    merge,
    run_peers,
    write,
)
from neuroplanner.io import read_json
from neuroplanner.world.stacking import ipc2023 as ipc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="the results JSON")
    ap.add_argument("--peers", default=None, help="comma list of lama,gbfs-ff,wl-gbfs")
    ap.add_argument("--limits", default=None, help="comma list of peer=seconds of CPU")
    ap.add_argument("--memory", type=int, default=None, help="MiB per task")
    ap.add_argument("--sets", default="easy,medium,hard", help="comma list of easy,medium,hard")
    ap.add_argument("--ids", default="", help="comma list of instance ids (default: all 30)")
    ap.add_argument("--merge", action="store_true", help="replace only these peers in --out")
    ap.add_argument(
        "--join",
        nargs="+",
        type=Path,
        default=None,
        help="no run: join result files (each peer's parts run on different tasks, then the "
        "peers side by side) into --out",
    )
    a = ap.parse_args()
    if a.join:
        by_peers: dict[tuple[str, ...], list[dict]] = {}
        for path in a.join:
            part = read_json(path, "peers' results")
            assert isinstance(part, dict)
            by_peers.setdefault(tuple(part["config"]["peers"]), []).append(part)
        joined = [concat(parts) for parts in by_peers.values()]
        res = joined[0]
        for other in joined[1:]:
            res = merge(res, other)
        write(a.out, res)
        print(markdown(res))
        return
    cfg = PeerConfig()
    if a.peers is not None:
        cfg = replace(cfg, peers=tuple(p for p in a.peers.split(",") if p))
    if a.limits:
        lim = dict(cfg.limits_s)
        lim.update({k: float(v) for k, v in (x.split("=") for x in a.limits.split(","))})
        cfg = replace(cfg, limits_s=tuple(sorted(lim.items())))
    if a.memory is not None:
        cfg = replace(cfg, memory_mib=a.memory)
    ids = {int(x) for x in a.ids.split(",") if x}
    sets = tuple(s for s in ipc.TEST_SETS if s.folder.split("/")[1] in a.sets.split(","))
    with tempfile.TemporaryDirectory(prefix="ipc2023-tasks-") as tmp:
        ipc.write_tasks(Path(tmp), sets)
        tasks = [
            (ipc.task_name(s.folder, k), Path(tmp) / ipc.task_name(s.folder, k), b)
            for s in sets
            for k, b, _ in s.sizes()
            if not ids or k in ids
        ]
        partial = a.out.with_suffix(f".{'-'.join(cfg.peers)}.partial.json")
        res = run_peers(
            cfg, Path(tmp) / "domain.pddl", tasks, lambda m: print(m, flush=True), partial
        )
    if a.merge and a.out.exists():
        old = read_json(a.out, "peers' results")
        assert isinstance(old, dict)
        res = merge(old, res)
    write(a.out, res)
    partial.unlink(missing_ok=True)
    print(markdown(res))


if __name__ == "__main__":
    main()
