"""Measure a hand's pushing geometry for roll.toml's [actions.NAME] (`reach`, `contact`, `lowest`):
pose an agent's hand as a push would (pointing down or palm forward, yawed, leaned, closed or open),
then cast horizontal rays at it from ahead, against the push, on a grid of heights and lateral offsets,
and vertical rays up from below. Prints, per height above the TCP, how far the hand's most forward
surface lies ahead of the TCP along the push and how wide it is there, and the hand's lowest point.

    .venv/bin/python scripts/hand_geometry.py panda --pose down --yaw-offset 90 --closure 1

Pushing along +x from the work area's centre; the TCP is held 0.25 m above the table while the rays
are cast (the arm is settled there by the position controller, the object absent).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from affcli.sim.control import Agent
from affcli.sim.robots import get_agent
from affcli.sim.scenarios.pushing import hand_quat, tilted
from affcli.sim.world import World

TCP = np.array([0.0, 0.0, 0.25])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("agent")
    ap.add_argument("--pose", choices=("down", "palm"), default="down")
    ap.add_argument("--yaw-offset", type=float, default=0.0, help="deg, hand yaw relative to the push heading")
    ap.add_argument("--tilt", type=float, default=0.0, help="deg, lean about the axis across the push")
    ap.add_argument("--closure", type=float, default=1.0)
    ap.add_argument("--step", type=float, default=0.0025, help="m, grid spacing of the rays")
    args = ap.parse_args()

    with World() as world:
        p, cid = world.p, world.cid
        agent = Agent(world, get_agent(args.agent))
        quat = tilted(p, hand_quat(p, args.pose, math.radians(args.yaw_offset)), 0.0, math.radians(args.tilt))
        err = agent.move_to(TCP, quat, 1.5, closure_to=args.closure)
        agent.wait(0.5)
        pos, _ = agent.tcp_pose()
        print(f"{args.agent}: TCP at {np.round(pos, 4).tolist()} (IK error {err * 1000:.1f} mm), closure {agent.closure():.2f}")
        heights = np.arange(-0.06, 0.12 + 1e-9, args.step)
        lateral = np.arange(-0.12, 0.12 + 1e-9, args.step)
        # horizontal rays from 0.4 m ahead of the TCP back along -x: the first hit on the hand is its
        # leading surface at that height and lateral offset
        starts = [[pos[0] + 0.4, pos[1] + y, pos[2] + z] for z in heights for y in lateral]
        ends = [[pos[0] - 0.4, s[1], s[2]] for s in starts]
        hits = p.rayTestBatch(starts, ends, physicsClientId=cid)
        ahead = np.full((len(heights), len(lateral)), np.nan)
        for k, h in enumerate(hits):
            if h[0] == agent.body:
                ahead.flat[k] = h[3][0] - pos[0]
        print("height above TCP (m) | leading surface ahead of TCP (m) | its lateral span (m, + = left) | width (m)")
        for i, z in enumerate(heights):
            row = ahead[i]
            if np.all(np.isnan(row)):
                continue
            lead = np.nanmax(row)
            near = lateral[row >= lead - 0.003]  # within 3 mm of the most forward point
            print(f"{z:+.4f} | {lead:+.4f} | {near.min():+.3f} .. {near.max():+.3f} | {np.sum(~np.isnan(row)) * args.step:.3f}")
        # vertical rays from below: the hand's lowest point
        grid = [[pos[0] + x, pos[1] + y, pos[2] - 0.2] for x in lateral for y in lateral]
        up = p.rayTestBatch(grid, [[g[0], g[1], pos[2] + 0.2] for g in grid], physicsClientId=cid)
        low = [h[3][2] - pos[2] for h in up if h[0] == agent.body]
        print(f"lowest point: {min(low):+.4f} m above the TCP")
        agent.close()


if __name__ == "__main__":
    main()
