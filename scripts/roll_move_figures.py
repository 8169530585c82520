"""Figures for docs/scenarios.md from the default `roll` and `move` collections.

    .venv/bin/python scripts/roll_move_figures.py [--datasets datasets] [--out docs/img]

Writes roll_depth.png, roll_paths.png, roll_ur10_joints.png, move_depth.png, move_targets.png and
move_effect.png, and prints the markdown tables used in docs/scenarios.md (outcomes per direction,
roll distances, move target errors).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from affcli.data.store import DatasetStore

DIR_COLORS = {"left": "tab:blue", "right": "tab:orange", "straight": "tab:green"}


def _names(s: DatasetStore) -> dict[str, np.ndarray]:
    m = s.manifest
    out = {
        "object": np.array([m["objects"][c]["name"] for c in s.read("object")]),
        "agent": np.array([list(m["agents"])[c] for c in s.read("agent")]),
        "action": np.array([m["actions"][c] for c in s.read("action")]),
        "outcome": np.array([m["outcomes"][c] for c in s.read("outcome")]),
    }
    if "directions" in m:
        out["direction"] = np.array([m["directions"][int(c)] for c in s.read("direction")[:, 0]])
    return out


def depth_panels(s: DatasetStore, names: dict, out: Path, title: str) -> None:
    objects = [o["name"] for o in s.manifest["objects"]]
    fig = Figure(figsize=(2.2 * len(objects), 2.6), layout="constrained")
    axes = fig.subplots(1, len(objects), squeeze=False)[0]
    depth = s.read("depth")
    for ax, name in zip(axes, objects):
        row = int(np.flatnonzero(names["object"] == name)[0])
        ax.imshow(depth[row], cmap="viridis_r", vmin=depth.min(), vmax=np.percentile(depth, 99))
        ax.set_title(name, fontsize=8)
        ax.set_axis_off()
    fig.suptitle(title, fontsize=9)
    fig.savefig(out, dpi=110)


def roll_figures(path: Path, img: Path) -> None:
    s = DatasetStore.open(path)
    n = _names(s)
    depth_panels(s, n, img / "roll_depth.png", "roll: depth at the start pose (camera straight down, 19 cm field)")

    # top-down object paths: rolling ones run on after the hand stops
    objects = [o["name"] for o in s.manifest["objects"]]
    effect = s.read("effect")
    fig = Figure(figsize=(2.4 * len(objects), 2.8), layout="constrained")
    axes = fig.subplots(1, len(objects), squeeze=False, sharex=True, sharey=True)[0]
    for ax, name in zip(axes, objects):
        for i in np.flatnonzero(n["object"] == name):
            style = "-" if n["outcome"][i] == "rolled" else ":"
            # world x = straight (up in the plot), world y = left (left in the plot)
            ax.plot(-effect[i, :, 1], effect[i, :, 0], style, color=DIR_COLORS[n["direction"][i]], lw=0.8)
        ax.set_title(name, fontsize=8)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("straight [m]")
    for ax in axes:
        ax.set_xlabel("← left   right → [m]", fontsize=7)
    fig.suptitle("roll: object paths seen from above, all agents and actions (solid: rolled, dotted: not; "
                 "blue left, orange right, green straight)", fontsize=9)
    fig.savefig(img / "roll_paths.png", dpi=110)

    # the two UR10 pushes of one object and direction: same outcome, different joints
    sel = (n["object"] == "sphere") & (n["direction"] == "straight") & (n["agent"] == "ur10")
    joints = s.read("joints/ur10")
    names = s.manifest["agents"]["ur10"]["joints"]
    fig = Figure(figsize=(9, 3.2), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    t = np.linspace(0, 1, joints.shape[1])
    for ax, action in zip(axes, ("push_fingers", "push_palm")):
        row = int(np.flatnonzero(sel & (n["action"] == action))[0])
        for k in range(6):
            ax.plot(t, joints[row, :, k], label=names[k])
        ax.set_title(f"ur10 {action}: sphere, straight → {n['outcome'][row]}", fontsize=9)
        ax.set_xlabel("normalised time")
    axes[0].set_ylabel("joint angle [rad]")
    axes[1].legend(fontsize=6)
    fig.savefig(img / "roll_ur10_joints.png", dpi=110)

    # tables
    after = s.read("roll_distance")[:, 0]
    print("| object | split | direction | kuka push | ur10 push_fingers | ur10 push_palm | travel after contact (rolled) |")
    print("|---|---|---|---|---|---|---|")
    split = {o["name"]: o["split"] for o in s.manifest["objects"]}
    for name in objects:
        for d in ("left", "right", "straight"):
            cells = []
            rolled_after = []
            for agent, action in (("kuka", "push"), ("ur10", "push_fingers"), ("ur10", "push_palm")):
                sel = (n["object"] == name) & (n["direction"] == d) & (n["agent"] == agent) & (n["action"] == action)
                r = int((n["outcome"][sel] == "rolled").sum())
                cells.append(f"{r}/{int(sel.sum())} rolled")
                rolled_after += list(after[sel & (n["outcome"] == "rolled")])
            span = f"{min(rolled_after) * 100:.0f}–{max(rolled_after) * 100:.0f} cm" if rolled_after else "–"
            print(f"| {name} | {split[name]} | {d} | " + " | ".join(cells) + f" | {span} |")


def move_figures(path: Path, demos_path: Path, img: Path) -> None:
    s = DatasetStore.open(path)
    n = _names(s)
    depth_panels(s, n, img / "move_depth.png", "move: depth at the start pose")
    objects = [o["name"] for o in s.manifest["objects"]]
    pose, target, effect = s.read("object_pose"), s.read("target"), s.read("effect")
    final = pose[:, :2] + effect[:, -1, :2]
    fig = Figure(figsize=(2.8 * len(objects), 3.0), layout="constrained")
    axes = fig.subplots(1, len(objects), sharex=True, sharey=True)
    for ax, name in zip(axes, objects):
        sel = np.flatnonzero(n["object"] == name)
        for i in sel:
            ax.plot([target[i, 1], final[i, 1]], [target[i, 0], final[i, 0]], color="0.6", lw=0.6)
        ax.scatter(target[sel, 1], target[sel, 0], s=8, marker="x", color="tab:red", label="target")
        ax.scatter(final[sel, 1], final[sel, 0], s=6, color="tab:blue", label="final")
        ax.scatter(pose[sel, 1], pose[sel, 0], s=4, color="k", label="start")
        err = s.read("final_error")[sel, 0]
        ax.set_title(f"{name} ({n['action'][sel[0]]}): error median {np.median(err) * 100:.1f} cm", fontsize=8)
        ax.invert_xaxis()  # +y (left) on the left, as seen from behind the robot
        ax.set_aspect("equal")
        ax.set_xlabel("y [m]")
    axes[0].set_ylabel("x [m] (away from the robot)")
    axes[-1].legend(fontsize=6)
    fig.suptitle("move: xArm 7 rollouts, target vs final object position (seen from above)", fontsize=9)
    fig.savefig(img / "move_targets.png", dpi=110)

    demos = DatasetStore.open(demos_path)
    dn = _names(demos)
    fig = Figure(figsize=(9, 3.2), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    t = np.linspace(0, 1, effect.shape[1])
    for ax, (store, names, label) in zip(axes, ((s, n, "xArm 7"), (demos, dn, "experimenter demo"))):
        eff = store.read("effect")
        for name, color in zip(objects, ("tab:blue", "tab:orange", "tab:green", "tab:red")):
            i = int(np.flatnonzero(names["object"] == name)[0])
            ax.plot(t, np.linalg.norm(eff[i, :, :2], axis=1), color=color, label=f"{name} ({names['action'][i]})")
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("normalised time")
    axes[0].set_ylabel("object displacement [m]")
    axes[0].legend(fontsize=7)
    fig.savefig(img / "move_effect.png", dpi=110)

    for store, label in ((s, "robot"), (demos, "demos")):
        names = _names(store)
        err = store.read("final_error")[:, 0]
        print(f"| store | object | action | rollouts | reached (≤ 3 cm) | error median | p90 | max |")
        print("|---|---|---|---|---|---|---|---|")
        for name in objects:
            sel = names["object"] == name
            e = err[sel]
            print(f"| {label} | {name} | {names['action'][sel][0]} | {int(sel.sum())} | {int((e <= 0.03).sum())} | "
                  f"{np.median(e) * 100:.1f} cm | {np.percentile(e, 90) * 100:.1f} cm | {e.max() * 100:.1f} cm |")
    off = target[:, :2] - pose[:, :2]
    dist = np.linalg.norm(off, axis=1)
    heading = np.degrees(np.arctan2(off[:, 1], off[:, 0]))
    print(f"targets: distance {dist.min():.3f}–{dist.max():.3f} m, heading {heading.min():.0f}°..{heading.max():.0f}°")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--datasets", type=Path, default=Path("datasets"))
    ap.add_argument("--out", type=Path, default=Path("docs/img"))
    a = ap.parse_args()
    roll_figures(a.datasets / "roll.zarr", a.out)
    move_figures(a.datasets / "move.zarr", a.datasets / "move-demos.zarr", a.out)


if __name__ == "__main__":
    main()
