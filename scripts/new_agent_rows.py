"""Rows of a store for scripts/new_agent.sh's demo stores, as one `dataset filter --rollouts` list: an
agent's first K rollouts of each training object (of OBJECTS only, if given) and, with --with-others,
every training rollout of the other agents (so that the new agent's rollouts share tuples with theirs).

    .venv/bin/python scripts/new_agent_rows.py datasets/grasp.zarr baxter 8
"""

from __future__ import annotations

import argparse

import numpy as np

from affcli.data.tuples import load_rollouts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("store")
    ap.add_argument("agent")
    ap.add_argument("k", type=int, help="rollouts of the agent per training object (its first ones in the store)")
    ap.add_argument("--objects", default="", help="comma-separated object names: only these (default: every training object)")
    ap.add_argument("--with-others", action="store_true", help="also every training rollout of the other agents")
    args = ap.parse_args()
    ro = load_rollouts(args.store)
    train, agent = ro.train_mask(), ro.agents.index(args.agent)
    names = [o["name"] for o in ro.manifest["objects"]]
    wanted = {names.index(n) for n in args.objects.split(",") if n} or set(np.unique(ro.object[train]).tolist())
    rows = [r for o in sorted(wanted) for r in np.flatnonzero(train & (ro.agent == agent) & (ro.object == o))[:args.k]]
    if args.with_others:
        rows += np.flatnonzero(train & (ro.agent != agent)).tolist()
    print(",".join(str(r) for r in sorted(rows)))


if __name__ == "__main__":
    main()
