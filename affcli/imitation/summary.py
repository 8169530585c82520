"""What imitation reports: the outcome of a command (JSON), notes a user must see, the per-object
tables, imitation.md / imitation.json, the joint trajectory as CSV for a real xArm, and the video."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from affcli.imitation.execute import Result
from affcli.imitation.generate import AGENT, Generated
from affcli.io import atomic_write_text, output_dir

XARM_MAX_SPEED = math.pi  # rad/s, the real xArm 7's joint speed limit (180°/s), checked on export; a robot's spec, no scenario key
CLASSES = {"push": "non-rollable", "strike": "rollable"}


@dataclass
class Outcome:
    """What `imitate` produced: one result per query, the run's settings, and where files went."""

    results: list[Result]
    checkpoint: str
    given: str  # what the model was conditioned on, in words
    threshold: float
    wall_s: float
    table: list[dict] = field(default_factory=list)  # per object kind (--all)
    written: list[Path] = field(default_factory=list)
    generated: Generated | None = None  # a single query's action (for --out and --export-rate)
    notes: list[str] = field(default_factory=list)  # lines a user must see (clipping, refusals)

    def to_json(self) -> dict:
        return {"checkpoint": self.checkpoint, "given": self.given, "threshold_m": self.threshold,
                "wall_s": round(self.wall_s, 2), "table": self.table, "results": [_result_json(r) for r in self.results],
                "notes": self.notes}


def _result_json(r: Result) -> dict:
    d = asdict(r)
    return {k: (round(v, 6) if isinstance(v, float) else v) for k, v in d.items()}


def notes(results: list[Result], T: int, single: bool) -> list[str]:
    """The lines a user must see: how each action was clipped (for one query always, for a store the
    clipped ones and a count of clipped closures), and which demos were refused as ambiguous."""
    out = []
    if single:
        out.append(results[0].clip.describe(T))
    else:
        out += [f"demo {r.index}: {r.clip.describe(T)}" for r in results if r.clip.samples]
        closure = sum(r.clip.closure_samples > 0 for r in results)
        if closure:
            out.append(f"{closure} of {len(results)} actions had their gripper closure clipped into [0, 1] "
                       f"(by up to {max(r.clip.closure_excess for r in results):.2g})")
    refused = [r.index for r in results if r.refused]
    if refused:
        out.append(f"{len(refused)} demos not executed: their generated action is flagged ambiguous and not predicted to "
                   f"cause the demo's effect (--force executes them): {refused}")
    kept = [r.index for r in results if r.ambiguous and not r.refused and r.feasible]
    if kept and not single:
        out.append(f"{len(kept)} demos flagged ambiguous were executed: the model predicts their mean action causes "
                   f"the demo's effect: {kept}")
    return out


# -- tables -----------------------------------------------------------------------------------------
def summarize(results: list[Result], threshold: float) -> list[dict]:
    """Per object, per class (rollable / non-rollable) and overall: n, success rate (refused demos
    count as failures), error median / 90th percentile / max over the executed ones, how often the
    expected behaviour (rolled or not) happened, and how many actions were clipped, flagged ambiguous
    or refused."""
    groups: dict[str, list[Result]] = {}
    for r in results:
        groups.setdefault(r.object, []).append(r)
    kinds = {r.object: r.kind for r in results}
    rows = [_row(name, kinds[name], rs) for name, rs in groups.items()]
    for kind, label in CLASSES.items():
        rs = [r for r in results if r.kind == kind]
        if rs and len({r.object for r in rs}) > 1:
            rows.append(_row(f"all {label}", kind, rs))
    if len(groups) > 1:
        rows.append(_row("all", None, results))
    return rows


def _row(name: str, kind: str | None, rs: list[Result]) -> dict:
    err = np.array([r.error for r in rs if r.error is not None])
    ok = sum(bool(r.success) for r in rs)
    pct = lambda q: float(np.percentile(err, q)) * 100 if len(err) else None  # noqa: E731
    return {
        "object": name, "class": CLASSES.get(kind, "both") if kind else "both", "n": len(rs),
        "executed": int(sum(r.executed for r in rs)), "success": ok, "success_rate": ok / len(rs),
        "median_cm": pct(50), "p90_cm": pct(90), "max_cm": float(err.max()) * 100 if len(err) else None,
        "behaviour_ok": int(sum(bool(r.behaviour_ok) for r in rs)),
        "clipped": int(sum(r.clip.samples > 0 for r in rs)), "ambiguous": int(sum(r.ambiguous for r in rs)),
        "refused": int(sum(r.refused for r in rs)),
    }


def _cm(v) -> str:
    return "–" if v is None else f"{v:.1f} cm"


def table_markdown(table: list[dict], threshold: float) -> str:
    lines = [f"| object | class | n | success (< {threshold * 100:g} cm) | median error | p90 error | max error | behaviour as expected | clipped | ambiguous / refused |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for t in table:
        lines.append(f"| {t['object']} | {t['class']} | {t['n']} | {t['success']}/{t['n']} ({100 * t['success_rate']:.0f} %) | "
                     f"{_cm(t['median_cm'])} | {_cm(t['p90_cm'])} | {_cm(t['max_cm'])} | {t['behaviour_ok']}/{t['n']} | {t['clipped']} | {t['ambiguous']} / {t['refused']} |")
    return "\n".join(lines)


def rows_markdown(results: list[Result]) -> str:
    lines = ["| demo | object | error | rolled (travel after contact) | behaviour | success | xarm7 std (norm.) | ambiguous | "
             "predicted to cause the effect | duration | clipping |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        err = "not executed" if r.error is None else f"{r.error * 100:.2f} cm"
        rolled = "–" if r.rolled is None else f"{'yes' if r.rolled else 'no'} ({r.travel_after_contact * 100:.1f} cm)"
        yes = lambda v: "–" if v is None else ("yes" if v else "no")  # noqa: E731
        clip = "none" if not r.clip.samples else f"{r.clip.samples} samples, max {r.clip.max_excess:.3g}"
        lines.append(f"| {r.index} | {r.object} | {err} | {rolled} | {yes(r.behaviour_ok)} | {yes(r.success)} | "
                     f"{r.mean_std_norm:.3f} | {yes(r.ambiguous)} | {yes(r.feasible)} | {r.duration:.2f} s | {clip} |")
    return "\n".join(lines)


# -- files ------------------------------------------------------------------------------------------
def write_outputs(out: Path, outcome: Outcome, ic) -> list[Path]:
    """imitation.json always; imitation.md with the table and per-demo rows for --all; for one query
    xarm7.npy / xarm7_std.npy (generated, T x 8) and with --export-rate xarm7_joints.csv.
    `ic`: the command's ImitateConfig."""
    from affcli.io import write_npy

    out = output_dir(Path(out))
    written = []
    if outcome.generated is not None:
        write_npy(out / f"{AGENT}.npy", outcome.generated.action)
        write_npy(out / f"{AGENT}_std.npy", outcome.generated.std)
        written += [out / f"{AGENT}.npy", out / f"{AGENT}_std.npy"]
        if ic.export_rate is not None:
            g = outcome.generated
            written.append(export_csv(out / f"{AGENT}_joints.csv", g.action, g.duration, ic.export_rate))
            speed = peak_speed(g.action, g.duration)
            if speed > XARM_MAX_SPEED:
                outcome.notes.append(f"the exported trajectory's peak joint speed is {speed:.2f} rad/s, above the real "
                                     f"xArm 7's {XARM_MAX_SPEED:.2f} rad/s: slow it down before sending it to a robot")
    if ic.all:
        text = (f"# affcli imitate: {ic.demo}\n\ncheckpoint `{outcome.checkpoint}`; given: {outcome.given}; "
                f"success: final object position within {ic.threshold * 100:g} cm of the demonstrated one; "
                f"wall time {outcome.wall_s:.0f} s\n\n{table_markdown(outcome.table, ic.threshold)}\n\n"
                + "".join(f"- {n}\n" for n in outcome.notes)
                + f"\n## Per demo\n\n{rows_markdown(outcome.results)}\n")
        written.append(atomic_write_text(out / "imitation.md", text))
    written.append(atomic_write_text(out / "imitation.json", json.dumps({**outcome.to_json(), "files": [str(p) for p in written]}, indent=1)))
    return written


def export_csv(path: Path, action: np.ndarray, duration: float, rate: float) -> Path:
    """Joint angles (rad) of the arm at `rate` Hz over the playback duration: header t,j1..j7, t in s
    from the start. The gripper closure is left out: the move action keeps the gripper closed."""
    n = int(math.floor(duration * rate + 1e-9)) + 1
    t = np.arange(n) / rate
    if t[-1] < duration - 1e-9:  # end exactly at the final pose
        t = np.append(t, duration)
    s = np.linspace(0.0, 1.0, len(action))
    q = np.stack([np.interp(t / duration, s, action[:, j]) for j in range(action.shape[1] - 1)], axis=1)
    joints = q.shape[1]
    lines = ["t," + ",".join(f"j{j + 1}" for j in range(joints))]
    lines += [f"{tk:.6f}," + ",".join(f"{v:.6f}" for v in row) for tk, row in zip(t, q)]
    return atomic_write_text(path, "\n".join(lines) + "\n")


def peak_speed(action: np.ndarray, duration: float) -> float:
    """Largest arm joint speed (rad/s) of the action played over `duration` s."""
    dt = duration / max(len(action) - 1, 1)
    return float(np.abs(np.diff(action[:, :-1], axis=0)).max(initial=0.0) / dt)


def write_video(path: Path, demo, execution, result: Result, fps: int) -> list[Path]:
    """The video hook: the demo and its executed imitation side by side (`sim.render.write_video`),
    an mp4 and a PNG still; the execution must have been traced (its object poses per tick)."""
    from affcli.sim.render import VideoConfig, write_video as render

    return render(path, demo, execution, result, VideoConfig(fps=fps))
