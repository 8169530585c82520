"""Summaries and plots of a dataset store, for `affcli dataset info|show`."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from affcli.data.schema import schema_version
from affcli.data.store import DatasetStore
from affcli.errors import InputError, StoreError


def dataset_info(store: DatasetStore) -> dict[str, Any]:
    """A JSON-ready summary: scenario, agents, objects, status, and outcome counts over committed rows."""
    m = store.manifest
    agents = list(m["agents"])
    objects = [
        {"name": obj["name"], "params": obj.get("params", {}), "split": obj.get("split")}
        for obj in m["objects"]
    ]
    # Task keys beyond object/outcome that group tuples and have names in the manifest (roll's
    # direction: manifest["directions"]), so the table shows e.g. which directions roll.
    tasks = [k for k in m.get("tuple_by", []) if k not in ("agent", "object", "action", "outcome")
             and isinstance(m.get(f"{k}s"), list) and k in store.specs]
    task_codes = [np.round(store.read(k).reshape(store.committed, -1)[:, 0]).astype(int).tolist() for k in tasks]
    # One tuple of codes per committed rollout; count each distinct (agent, object, action, tasks, outcome).
    codes = zip(
        store.read("agent").tolist(),
        store.read("object").tolist(),
        store.read("action").tolist(),
        store.read("outcome").tolist(),
        *task_codes,
    )
    counts = Counter(codes)
    outcomes = [
        {
            "agent": _entry(store, "agents", agents, a),
            "object": _entry(store, "objects", objects, o)["name"],
            "action": _entry(store, "actions", m["actions"], act),
            **{k: _entry(store, f"{k}s", m[f"{k}s"], c) for k, c in zip(tasks, task)},
            "outcome": _entry(store, "outcomes", m["outcomes"], out),
            "count": n,
        }
        for (a, o, act, out, *task), n in counts.items()
    ]
    outcomes.sort(key=lambda row: (row["agent"], row["object"], row["action"], *(row[k] for k in tasks), row["outcome"]))
    return {
        "path": str(store.path),
        "scenario": m["scenario"],
        "status": m["status"],
        "schema_version": schema_version(m),
        "derivation": m.get("derivation"),  # where a merged, filtered, split or migrated store came from
        "rollouts": store.committed,
        "n_rows": store.n_rows,
        "T": m.get("T"),
        "image_size": m.get("image_size"),
        "effect": m.get("effect"),
        "agents": agents,
        "actions": m["actions"],
        "objects": objects,
        "tasks": tasks,
        "outcomes": outcomes,
    }


def rollout_summary(store: DatasetStore, index: int) -> dict[str, str]:
    """Names of the agent, object, action and outcome of one committed rollout."""
    if not 0 <= index < store.committed:
        raise InputError(f"rollout {index} is out of range: {store.path} has {store.committed} rollouts")
    return row_names(store, np.array([index]))[0]


def row_names(store: DatasetStore, rows: np.ndarray) -> list[dict[str, str]]:
    """Names of the agent, object, action and outcome of each of the given committed rows."""
    m = store.manifest
    tables = {"agent": ("agents", list(m["agents"])), "object": ("objects", [o["name"] for o in m["objects"]]),
              "action": ("actions", m["actions"]), "outcome": ("outcomes", m["outcomes"])}
    codes = {key: store.read(key, rows).tolist() for key in tables}
    return [{key: _entry(store, table, entries, int(codes[key][i])) for key, (table, entries) in tables.items()}
            for i in range(len(rows))]


def _entry(store: DatasetStore, table: str, entries: list, code: int) -> Any:
    """entries[code]; StoreError (not IndexError) when a stored code does not index its manifest table."""
    if not 0 <= code < len(entries):
        raise StoreError(
            f"{store.path}: a stored code {code} does not index the manifest table {table!r} "
            f"({len(entries)} entries); run `affcli dataset validate {store.path}`"
        )
    return entries[code]


def show_rollout(store: DatasetStore, index: int, out_png: str | Path) -> Path:
    """Plot one rollout (depth image, effect and joint trajectories) to a PNG; returns its path."""
    # Figure + Agg canvas directly: no pyplot, so no GUI backend and no global figure state.
    from matplotlib.figure import Figure

    names = rollout_summary(store, index)
    m = store.manifest
    specs = store.specs
    row = [index]
    joints_name = f"joints/{names['agent']}"
    panels = [name for name in ("depth", "effect", joints_name) if name in specs]

    fig = Figure(figsize=(5 * max(1, len(panels)), 4.2), layout="constrained")
    axes = fig.subplots(1, max(1, len(panels)), squeeze=False)[0]
    for ax, name in zip(axes, panels):
        if name == "depth":
            depth = store.read("depth", row)[0]  # (H, W) metres
            image = ax.imshow(depth, cmap="viridis")
            fig.colorbar(image, ax=ax, label="depth [m]")
            ax.set_title("depth before the action")
            ax.set_axis_off()
        elif name == "effect":
            effect = _as_trajectory(store.read("effect", row)[0])  # (T, d)
            info = m.get("effect", {})
            label = info.get("name", "effect")
            t = np.linspace(0.0, 1.0, len(effect))
            for k in range(effect.shape[1]):
                ax.plot(t, effect[:, k], label=f"{label}[{k}]")
            ax.set_xlabel("normalised time t")
            ax.set_ylabel(f"{label} [{info.get('units', '?')}]")
            ax.set_title("effect")
            ax.legend(fontsize="small")
        else:
            joints = _as_trajectory(store.read(name, row)[0])  # (T, dof)
            joint_names = m["agents"][names["agent"]].get("joints", [])
            channel = m.get("action_channel", "measured")
            # the other recording of the same action, dashed in the same colours (stores since action_channel)
            other = next((f"{c}/{names['agent']}" for c in ("commanded", "measured") if c != channel
                          and f"{c}/{names['agent']}" in specs), None)
            beside = _as_trajectory(store.read(other, row)[0]) if other else None
            t = np.linspace(0.0, 1.0, len(joints))
            for k in range(joints.shape[1]):
                label = joint_names[k] if k < len(joint_names) else f"joint {k}"
                (line,) = ax.plot(t, joints[:, k], label=label)
                if beside is not None:
                    ax.plot(t, beside[:, k], "--", color=line.get_color(), linewidth=1)
            ax.set_xlabel("normalised time t")
            ax.set_ylabel("joint angle [rad]")
            ax.set_title(f"{names['agent']} joints ({channel}" + (f"; dashed: {other.split('/')[0]})" if other else ")"))
            ax.legend(fontsize="x-small")
    fig.suptitle(
        f"rollout {index}: {names['agent']} · {names['object']} · {names['action']} → {names['outcome']}"
    )
    from affcli.io import atomic_savefig

    out = Path(out_png)
    if not out.parent.is_dir():
        raise InputError(f"cannot write {out}: directory {out.parent} does not exist")
    atomic_savefig(fig, out, dpi=100, format="png")
    return out


MAX_SHEET = 100  # rollouts on one contact sheet: beyond it the tiles are too small to read


def show_rollouts(store: DatasetStore, rollouts: str | None, per_outcome: int | None, out_png: str | Path) -> list[Path]:
    """Plot many rollouts: a contact sheet of their depth images (each labelled object, agent, outcome)
    at `out_png`, and their effect trajectories overlaid, coloured by outcome, at `<stem>-effects.png`.
    The rollouts are a row list (data/rows.py) or the first `per_outcome` rows of each outcome."""
    from matplotlib.figure import Figure

    from affcli.data.rows import parse_rows
    from affcli.io import atomic_savefig

    m = store.manifest
    outcome = store.read("outcome")  # (N,) codes
    if per_outcome is not None:
        rows = np.sort(np.concatenate([np.flatnonzero(outcome == c)[:per_outcome] for c in range(len(m["outcomes"]))]))
    else:
        rows = parse_rows(rollouts or "", store.committed)
    if rows.size == 0 or rows.size > MAX_SHEET:
        raise InputError(f"{rows.size} rollouts selected; a contact sheet shows 1..{MAX_SHEET}")
    out = Path(out_png)
    effects_png = out.with_name(f"{out.stem}-effects.png")
    names = row_names(store, rows)
    depth = store.read("depth", rows)  # (n, H, W) metres
    effect = store.read("effect", rows).reshape(len(rows), -1, m.get("effect", {}).get("dim", 1))  # (n, T, d)

    cols = int(np.ceil(np.sqrt(len(rows))))
    grid = int(np.ceil(len(rows) / cols))
    sheet = Figure(figsize=(1.9 * cols, 2.1 * grid + 0.4), layout="constrained")
    axes = sheet.subplots(grid, cols, squeeze=False).ravel()
    lo, hi = float(depth.min()), float(depth.max())  # one colour scale, so the tiles compare
    for ax, i, image, n in zip(axes, rows, depth, names):
        ax.imshow(image, cmap="viridis", vmin=lo, vmax=hi)
        ax.set_title(f"{i}: {n['object']}\n{n['agent']} → {n['outcome']}", fontsize=7)
    for ax in axes:
        ax.set_axis_off()
    sheet.suptitle(f"{store.path.name}: depth before the action, {lo:.3f}..{hi:.3f} m")

    info = m.get("effect", {})
    dim = effect.shape[2]
    fig = Figure(figsize=(4.5 * dim, 3.8), layout="constrained")
    panels = fig.subplots(1, dim, squeeze=False)[0]
    colours = {name: f"C{k}" for k, name in enumerate(m["outcomes"])}
    t = np.linspace(0.0, 1.0, effect.shape[1])
    for k, ax in enumerate(panels):
        for trajectory, n in zip(effect, names):
            ax.plot(t, trajectory[:, k], color=colours[n["outcome"]], alpha=0.6, linewidth=1)
        ax.set_xlabel("normalised time t")
        ax.set_ylabel(f"{info.get('name', 'effect')}[{k}] [{info.get('units', '?')}]")
    shown = sorted({n["outcome"] for n in names}, key=m["outcomes"].index)
    from matplotlib.lines import Line2D

    panels[-1].legend([Line2D([], [], color=colours[o]) for o in shown],
                      [f"{o} ({sum(n['outcome'] == o for n in names)})" for o in shown], fontsize="small")
    fig.suptitle(f"{store.path.name}: effect of {len(rows)} rollouts by outcome")
    atomic_savefig(sheet, out, dpi=100, format="png")
    atomic_savefig(fig, effects_png, dpi=100, format="png")
    return [out, effects_png]


def _as_trajectory(values: np.ndarray) -> np.ndarray:
    """A per-row array as (T, d): a single vector (d,) becomes one time point."""
    return values.reshape(1, -1) if values.ndim == 1 else values.reshape(len(values), -1)


def outcome_table(summary: dict[str, Any]):
    """A rich Table: one row per (agent, object, action[, task keys]), one column per outcome that occurs."""
    from rich.table import Table

    outcome_names = sorted({row["outcome"] for row in summary["outcomes"]})
    columns = ("agent", "object", "action", *summary.get("tasks", []))
    grid: dict[tuple[str, ...], dict[str, int]] = {}
    for row in summary["outcomes"]:
        grid.setdefault(tuple(row[c] for c in columns), {})[row["outcome"]] = row["count"]
    table = Table(title="outcomes (rollout counts)")
    for column in columns:
        table.add_column(column)
    for name in outcome_names:
        table.add_column(name, justify="right")
    for key in sorted(grid):
        table.add_row(*key, *(str(grid[key].get(name, 0)) for name in outcome_names))
    return table


def export_rollout(store: DatasetStore, index: int, out: str | Path) -> list[Path]:
    """One rollout as query input files: object.png (16-bit mm), object.npy (m), effect.npy (T, d),
    effect_final.npz (only t = 1, the paper's imitation input) and AGENT.npy for the acting agent."""
    from affcli.io import output_dir, write_image_png, write_npy

    agent = rollout_summary(store, index)["agent"]  # also checks the index
    output_dir(Path(out), create=False)
    row = slice(index, index + 1)
    depth = store.read("depth", row)[0]  # everything is read before the folder is made
    effect = store.read("effect", row)[0]
    joints = store.read(f"joints/{agent}", row)[0]
    out = output_dir(Path(out))
    write_image_png(out / "object.png", depth)
    write_npy(out / "object.npy", depth)
    write_npy(out / "effect.npy", effect)
    np.savez(out / "effect_final.npz", t=np.ones(1, np.float32), y=effect[-1:].astype(np.float32))
    write_npy(out / f"{agent}.npy", joints)
    return [out / n for n in ("object.png", "object.npy", "effect.npy", "effect_final.npz", f"{agent}.npy")]
