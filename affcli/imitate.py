"""Effect-based direct imitation (paper §IV-D), executed and scored in simulation.

An experimenter moved an object (a `move --demos` store). The model is given the object's depth image
and the effect, by default only the final displacement at t = 1 as in the paper, and generates the
xArm 7's action (mean and std, normalised time). With execution, the demo's start state is rebuilt
exactly (`move.start_state` with the stored `object_pose`), the generated joint trajectory is played on
the simulated xArm 7 with position control (`move.execute`, measured by the same `recorded_rollout` as
collection), and the object's real final position is compared with the demonstrated one.

The model's trajectories live on normalised time, and the duration of a move rollout varies (a push
takes as long as its distance, a strike's stroke is learnt). The playback duration is therefore read
from the generated trajectory itself: a move rollout ends with the arm at rest for the scenario's
fixed `wait`, so D = wait / (1 - t_rest), where t_rest is when the generated arm comes to rest.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from affcli.errors import InputError
from affcli.io import atomic_write_text, output_dir

AGENT = "xarm7"
ROLLED = 0.03  # m of travel after the last hand contact that counts as rolled (as in `roll`)
REST_FRACTION = 0.25  # the arm is at rest once its per-sample joint change stays below this share of its peak
XARM_MAX_SPEED = math.pi  # rad/s, the real xArm 7's joint speed limit (180°/s), checked on export


@dataclass
class ImitateConfig:
    checkpoint: Path | None = None  # run or checkpoint folder; None: checkpoints/move or the newest move run
    demo: Path | None = None  # a `move --demos` store
    index: int | None = None  # one demo (default 0 when neither index nor all is given)
    all: bool = False  # every demo of the store, scored per object kind
    object_path: Path | None = None  # instead of a demo: a depth image ...
    effect_path: Path | None = None  # ... and effect observations (.npz t/y, .npy, .csv)
    execute: bool | None = None  # None: execute when a demo is given (only a demo has a start state)
    force: bool = False  # execute even an action whose std is flagged ambiguous
    threshold: float = 0.03  # m: success = final error below this
    effect_points: int = 1  # effect observations from a demo: 1 = the final displacement at t = 1
    video: Path | None = None  # mp4 of the demo and the imitation side by side (+ a PNG still)
    video_fps: int = 25  # frames per second of the video (fewer: a smaller file, faster to render)
    out: Path | None = None  # folder for the results (JSON, markdown, arrays, CSV)
    export_rate: float | None = None  # Hz: write the joint trajectory as CSV for a real xArm
    seed: int = 0  # torch's seed (prediction and physics are deterministic; kept for the convention)


@dataclass
class Demo:
    """One demonstration as the model and the simulator need it."""

    index: int
    object: str
    params: dict  # manifest object params (shape, sizes, action = push/strike, ...)
    pose: np.ndarray  # (4,) x, y, z, yaw as placed: rebuilds the start state exactly
    depth: np.ndarray  # (H, W) m, the object before the action
    effect: np.ndarray  # (T, 3) m, the object's displacement on normalised time

    @property
    def kind(self) -> str:
        return self.params["action"]  # push (non-rollable) or strike (rollable)


@dataclass
class Clip:
    """How a generated action was brought within the joint limits (never silently). The arm joints
    and the gripper closure are counted apart: a closure of 1.003 is the model's noise around "closed"
    and moves nothing, a joint beyond its limit is an action the arm cannot do."""

    samples: int = 0  # time samples with at least one arm joint outside its limits
    values: int = 0  # arm joint values outside the limits
    max_excess: float = 0.0  # rad, the largest distance of an arm joint beyond a limit
    joints: dict[str, float] = field(default_factory=dict)  # arm joint -> its largest excess (rad)
    closure_samples: int = 0  # samples whose gripper closure was outside [0, 1]
    closure_excess: float = 0.0  # its largest distance outside [0, 1]

    def describe(self, T: int) -> str:
        arm = "arm joints within their limits"
        if self.samples:
            worst = ", ".join(f"{j} by up to {v:.3g} rad" for j, v in self.joints.items())
            arm = f"clipped {self.values} arm joint values in {self.samples} of {T} samples to the joint limits ({worst})"
        if self.closure_samples:
            arm += f"; gripper closure clipped into [0, 1] in {self.closure_samples} samples (by up to {self.closure_excess:.2g})"
        return arm


@dataclass
class Result:
    """The imitation of one demo (or of one given effect): what was generated and what happened."""

    index: int | None
    object: str | None
    kind: str | None
    mean_std: float  # xarm7's mean predicted std, rad
    mean_std_norm: float  # the same in normalised units (what the ambiguity flag compares)
    ambiguity_threshold: float | None
    ambiguous: bool
    duration: float  # s, playback duration read from the generated trajectory
    clip: Clip
    executed: bool = False
    refused: bool = False  # ambiguous and not forced: not executed
    error: float | None = None  # m, final object position vs the demonstrated one (horizontal)
    travel_after_contact: float | None = None  # m
    rolled: bool | None = None
    behaviour_ok: bool | None = None  # rolled if rollable (strike), stayed with the hand if not (push)
    success: bool | None = None  # error < threshold
    demo_final: list[float] | None = None  # m, where the experimenter left the object
    final: list[float] | None = None  # m, where the robot left it


@dataclass
class Generated:
    """The model's action for one query."""

    mean: np.ndarray  # (T, 8) rad + closure, normalised time
    std: np.ndarray  # (T, 8)
    action: np.ndarray  # (T, 8) mean within the joint limits (what is executed or exported)
    clip: Clip
    duration: float  # s
    mean_std: float
    mean_std_norm: float
    threshold: float | None
    ambiguous: bool


# -- the model side ---------------------------------------------------------------------------------
def load_predictor(path: Path | None):
    """The move model: `path`, else checkpoints/move, else the newest run trained on a move dataset.
    InputError when it has no xarm7 channel."""
    from affcli import query

    if path is None:
        path = _default_checkpoint(Path("checkpoints"))
    pred = query.load(path)
    if AGENT not in pred.channels.traj or "effect" not in pred.channels.traj:
        raise InputError(f"checkpoint {pred.path} has no {AGENT} channel (channels {pred.names}); "
                         "imitation needs a model trained on `affcli collect move`")
    if "object" not in pred.names:
        raise InputError(f"checkpoint {pred.path} has no object channel (channels {pred.names})")
    return pred


def _default_checkpoint(root: Path) -> Path:
    from affcli import checkpoint

    try:
        checkpoint.resolve(root / "move")
        return root / "move"
    except InputError:  # no such run, or one without a checkpoint yet: the newest move run instead
        return checkpoint.newest_run(root, scenario="move")


def effect_observation(effect: np.ndarray, points: int) -> tuple[np.ndarray, np.ndarray]:
    """(t (k,), y (k, 3)): `points` observations of a demo's effect, evenly spaced and ending at t = 1
    (points = 1: only the final displacement, the paper's condition)."""
    if points < 1:
        raise InputError(f"--effect-points must be ≥ 1, got {points}")
    grid = np.linspace(0.0, 1.0, len(effect))
    t = np.linspace(0.0, 1.0, points + 1)[1:]
    y = np.stack([np.interp(t, grid, effect[:, j]) for j in range(effect.shape[1])], axis=1)
    return t, y


def joint_limits() -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(lower (8,), upper (8,), names) of the xArm 7's arm joints from its model, + closure [0, 1]."""
    from affcli.sim.robots import get_agent
    from affcli.sim.urdf import joint_limits as model_limits

    spec = get_agent(AGENT)
    lower, upper = model_limits(spec.composition, spec.arm_joints)
    return np.array([*lower, 0.0]), np.array([*upper, 1.0]), [*spec.arm_joints, "gripper_closure"]


def clip_to_limits(q: np.ndarray, lower: np.ndarray, upper: np.ndarray, names: list[str]) -> tuple[np.ndarray, Clip]:
    """q (T, 8) clipped into [lower, upper], with a report of what was clipped (arm joints and the
    closure, the last column, apart)."""
    excess = np.maximum(lower - q, 0.0) + np.maximum(q - upper, 0.0)  # (T, 8)
    out = excess > 0
    arm, arm_out = excess[:, :-1], out[:, :-1]
    clip = Clip(samples=int(arm_out.any(axis=1).sum()), values=int(arm_out.sum()), max_excess=float(arm.max(initial=0.0)),
                joints={names[j]: float(arm[:, j].max()) for j in range(arm.shape[1]) if arm_out[:, j].any()},
                closure_samples=int(out[:, -1].sum()), closure_excess=float(excess[:, -1].max(initial=0.0)))
    return np.clip(q, lower, upper), clip


def playback_duration(q: np.ndarray, cfg: dict) -> float:
    """Duration (s) of a move rollout whose action on normalised time is q (T, 8).

    A move rollout ends with the arm at rest for [motion] wait seconds, so D = wait / (1 - t_rest),
    where t_rest is when the arm's per-sample joint change falls below REST_FRACTION of its peak for
    good (interpolated between samples: one sample is 1% of the rollout). The result is bounded by
    the shortest rollout (approach + descend + the shortest action + wait) and by twice the longest
    push, so that a trajectory that never rests cannot ask for an absurd duration."""
    m = cfg["motion"]
    T = len(q)
    step = np.abs(np.diff(q[:, :-1], axis=0)).max(axis=1)  # (T-1,) rad per sample, arm joints
    level = REST_FRACTION * max(float(step.max()), 1e-9)
    moving = np.flatnonzero(step > level)
    k = int(moving[-1]) if len(moving) else 0
    # the change crosses `level` between interval k (above) and k + 1 (below); intervals sit at
    # their midpoints (k + 0.5) / (T - 1)
    nxt = float(step[k + 1]) if k + 1 < len(step) else 0.0
    frac = (float(step[k]) - level) / max(float(step[k]) - nxt, 1e-12)
    t_rest = min((k + 0.5 + min(max(frac, 0.0), 1.0)) / (T - 1), 1.0 - 1e-3)
    fixed = m["approach"] + m["descend"] + m["wait"]
    longest = fixed + (max(cfg["targets"]["distance"]) + m["standoff"]) / m["push_speed"]
    shortest = fixed + min(m["calibration_strokes"])
    return float(min(max(m["wait"] / (1.0 - t_rest), shortest), 2.0 * longest))


def generate(predictor, givens: list[dict], cfg: dict) -> list[Generated]:
    """The xArm action for each `given` (object image + effect observations), in one batched pass:
    mean and std, the mean brought within the joint limits (reported), and its playback duration."""
    lower, upper, names = joint_limits()
    out = []
    for pred in predictor.predict_many(givens, want=[AGENT], T=predictor.channels.T):  # the dataset's T
        r = pred[AGENT]
        mean = np.asarray(r.mean, dtype=float)
        action, clip = clip_to_limits(mean, lower, upper, names)
        out.append(Generated(mean, np.asarray(r.std, dtype=float), action, clip, playback_duration(action, cfg),
                             r.mean_std, r.mean_std_norm, r.threshold, r.ambiguous))
    return out


# -- demos and execution ----------------------------------------------------------------------------
def load_demos(path: Path):
    """The demo store's rows as `Demo`s, and its scenario config. StoreError/InputError on a missing
    or foreign store."""
    from affcli.data.tuples import load_rollouts

    path = Path(path)
    ro = load_rollouts(path)
    m = ro.manifest
    if m.get("scenario") != "move" or "object_pose" not in ro.extras:
        raise InputError(f"{path} is a {m.get('scenario')!r} store; imitation needs a `move` store (`affcli collect move --demos`)")
    demos = [Demo(i, m["objects"][int(c)]["name"], m["objects"][int(c)]["params"], ro.extras["object_pose"][i],
                  ro.depth[i], ro.effect[i].astype(float)) for i, c in enumerate(ro.object)]
    return demos, m["config"]


def check_compatible(predictor, cfg: dict) -> None:
    """The demo must look like the model's data: the same image size and trajectory length."""
    size = tuple(cfg["image_size"])
    if size != tuple(predictor.channels.image_size):
        raise InputError(f"the demos' images are {size}, the model's {tuple(predictor.channels.image_size)}")
    if predictor.channels.effect_dim != 3:
        raise InputError(f"checkpoint {predictor.path}: its effect has {predictor.channels.effect_dim} values per time point, "
                         "a move effect (object displacement) has 3")


class PoseTrace:
    """Tick hook for a video: the object's pose (position, quaternion) at every control tick."""

    def __init__(self, p, cid: int, body: int) -> None:
        self.p, self.cid, self.body = p, cid, body
        self.poses: list[tuple[np.ndarray, np.ndarray]] = []

    def __call__(self) -> None:
        pos, quat = self.p.getBasePositionAndOrientation(self.body, physicsClientId=self.cid)
        self.poses.append((np.array(pos), np.array(quat)))


@dataclass
class Execution:
    start: np.ndarray  # (3,) the object's settled start
    final: np.ndarray  # (3,) where the robot left it
    travel_after_contact: float  # m
    executed: np.ndarray  # (n, 8) measured joints + closure per control tick (60 Hz)
    poses: list  # per tick (position, quaternion) of the object, when traced


def run_execution(world, agents, demo: Demo, action: np.ndarray, duration: float, trace: bool = False) -> Execution:
    """Rebuild the demo's start state and play `action` ((T, 8), within the joint limits) over
    `duration` s on the simulated xArm 7 with position control (real physics), measured by the same
    `recorded_rollout` as a collected move rollout. `agents`: an AgentFactory of `world`."""
    from affcli.sim.scenarios.move import start_state
    from affcli.sim.scenarios.pushing import recorded_rollout

    body, start = start_state(world, {"name": demo.object, **demo.params}, demo.pose)
    hooks = [PoseTrace(world.p, world.cid, body)] if trace else []
    rec, executed = recorded_rollout(agents.load, AGENT, body, start, lambda agent: agent.replay(action, duration), hooks)
    agents.release()
    travel = rec.travel_after_contact() if rec.last_contact is not None else 0.0
    return Execution(start, rec.position(), travel, executed, hooks[0].poses if trace else [])


# -- the command ------------------------------------------------------------------------------------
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


def imitate(ic: ImitateConfig, progress=None) -> Outcome:
    """Run one imitation command (library form of `affcli imitate`); raises AffcliError on bad input."""
    t0 = time.perf_counter()
    _check_args(ic)  # before anything slow: a typo fails at once
    if ic.demo is not None and not Path(ic.demo).exists():
        raise InputError(f"demo store {ic.demo} does not exist (collect one with `affcli collect move --demos`)")
    import torch

    torch.manual_seed(ic.seed)
    predictor = load_predictor(ic.checkpoint)
    if ic.demo is not None:
        demos, cfg = load_demos(ic.demo)
        check_compatible(predictor, cfg)
        if ic.all:
            chosen = demos
        else:
            index = 0 if ic.index is None else ic.index
            if not 0 <= index < len(demos):
                raise InputError(f"--index {index} is out of range: {ic.demo} holds {len(demos)} demos (0..{len(demos) - 1})")
            chosen = [demos[index]]
        givens = [{"object": d.depth, "effect": effect_observation(d.effect, ic.effect_points)} for d in chosen]
        given = "object image + " + ("the final object displacement (t = 1)" if ic.effect_points == 1
                                     else f"{ic.effect_points} effect observations ending at t = 1")
    else:
        from affcli.query import given_from_files
        from affcli.sim.scenarios import load_config

        chosen = [None]
        givens = [given_from_files(predictor, ic.object_path, ic.effect_path, {})]
        cfg = load_config("move")  # the playback duration needs the scenario's timing
        given = f"object image {ic.object_path} + effect {ic.effect_path}"
    execute = ic.demo is not None if ic.execute is None else ic.execute
    gens = generate(predictor, givens, cfg)
    single = len(chosen) == 1 and not ic.all
    if single and execute and gens[0].ambiguous and not ic.force:
        g = gens[0]
        raise InputError(f"the generated {AGENT} action is ambiguous (mean std {g.mean_std_norm:.3g} normalised > "
                         f"threshold {g.threshold:.3g}): more than one action fits this effect; not executing it "
                         "(--force executes it anyway, --no-execute only generates it)")
    results, executions = _run(chosen, gens, ic, execute, progress)
    out = Outcome(results, str(predictor.path), given, ic.threshold, 0.0, generated=gens[0] if single else None)
    T = len(gens[0].mean)
    if single:
        out.notes.append(results[0].clip.describe(T))
    else:
        out.notes += [f"demo {r.index}: {r.clip.describe(T)}" for r in results if r.clip.samples]
        closure = sum(r.clip.closure_samples > 0 for r in results)
        if closure:
            out.notes.append(f"{closure} of {len(results)} actions had their gripper closure clipped into [0, 1] "
                             f"(by up to {max(r.clip.closure_excess for r in results):.2g})")
    refused = [r.index for r in results if r.refused]
    if refused:
        out.notes.append(f"{len(refused)} demos not executed: their generated action is flagged ambiguous (--force executes them): {refused}")
    if ic.all:
        out.table = summarize(results, ic.threshold)
    if ic.video is not None:
        from affcli.sim.render import VideoConfig, write_video

        out.written += write_video(ic.video, chosen[0], executions[0], results[0], VideoConfig(fps=ic.video_fps))
    out.wall_s = time.perf_counter() - t0
    if ic.out is not None:
        out.written += write_outputs(ic.out, out, ic)
    return out


def _check_args(ic: ImitateConfig) -> None:
    if (ic.demo is None) == (ic.object_path is None and ic.effect_path is None):
        raise InputError("give either --demo DEMOS.zarr or both --object IMAGE and --effect OBS")
    if ic.demo is None and (ic.object_path is None or ic.effect_path is None):
        raise InputError("without --demo, give both --object IMAGE and --effect OBS (e.g. effect_final.npz from `affcli dataset export`)")
    if ic.demo is None and ic.execute:
        raise InputError("--execute needs a demo from the simulator (--demo): only a demo has a start state to rebuild")
    if ic.all and ic.index is not None:
        raise InputError("give --index I or --all, not both")
    if (ic.all or ic.index is not None) and ic.demo is None:
        raise InputError("--index and --all select demos of a --demo store")
    if ic.all and ic.video is not None:
        raise InputError("--video shows one demo: use --index I instead of --all")
    if ic.all and ic.export_rate is not None:
        raise InputError("--export-rate exports one trajectory: use --index I instead of --all")
    if ic.video is not None and (ic.demo is None or ic.execute is False):
        raise InputError("--video shows a demo and its executed imitation: it needs --demo and execution")
    if ic.export_rate is not None and (not math.isfinite(ic.export_rate) or ic.export_rate <= 0):
        raise InputError(f"--export-rate must be a positive rate in Hz, got {ic.export_rate}")
    if ic.export_rate is not None and ic.out is None:
        raise InputError("--export-rate writes OUT/xarm7_joints.csv: give --out DIR")
    if not (math.isfinite(ic.threshold) and ic.threshold > 0):
        raise InputError(f"--threshold must be a positive distance, got {ic.threshold * 100:g} cm")
    if ic.video_fps < 1:
        raise InputError(f"--video-fps must be ≥ 1, got {ic.video_fps}")
    if ic.effect_points < 1:
        raise InputError(f"--effect-points must be ≥ 1, got {ic.effect_points}")
    if ic.video is not None and ic.video.suffix.lower() != ".mp4":
        raise InputError(f"--video writes an mp4 file: give a path ending in .mp4, got {ic.video}")


def _run(chosen: list, gens: list[Generated], ic: ImitateConfig, execute: bool, progress) -> tuple[list[Result], list[Execution | None]]:
    """Execute each generated action (unless refused) and score it; (results, executions)."""
    world = agents = None
    results: list[Result] = []
    executions: list[Execution | None] = [None] * len(chosen)
    try:
        for k, (demo, g) in enumerate(zip(chosen, gens)):
            r = Result(None if demo is None else demo.index, None if demo is None else demo.object,
                       None if demo is None else demo.kind, g.mean_std, g.mean_std_norm, g.threshold, g.ambiguous,
                       g.duration, g.clip)
            if execute and g.ambiguous and not ic.force:
                r.refused = True
            elif execute:
                if world is None:
                    from affcli.sim.control import AgentFactory
                    from affcli.sim.world import World

                    world = World()
                    agents = AgentFactory(world)
                ex = run_execution(world, agents, demo, g.action, g.duration, trace=ic.video is not None)
                demo_final = ex.start + demo.effect[-1]
                r.executed = True
                r.error = float(np.linalg.norm(ex.final[:2] - demo_final[:2]))
                r.travel_after_contact = ex.travel_after_contact
                r.rolled = ex.travel_after_contact > ROLLED
                r.behaviour_ok = r.rolled == (demo.kind == "strike")
                r.success = r.error < ic.threshold
                r.demo_final = [float(v) for v in demo_final]
                r.final = [float(v) for v in ex.final]
                executions[k] = ex
            results.append(r)
            if progress is not None:
                progress(k + 1, len(chosen))
    finally:
        if world is not None:
            world.close()
    return results, executions


# -- tables and files -------------------------------------------------------------------------------
CLASSES = {"push": "non-rollable", "strike": "rollable"}


def summarize(results: list[Result], threshold: float) -> list[dict]:
    """Per object, per class (rollable / non-rollable) and overall: n, success rate (refused demos
    count as failures), error median / 90th percentile / max over the executed ones, how often the
    expected behaviour (rolled or not) happened, and how many actions were clipped or refused."""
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
        "clipped": int(sum(r.clip.samples > 0 for r in rs)), "refused": int(sum(r.refused for r in rs)),
    }


def _cm(v) -> str:
    return "–" if v is None else f"{v:.1f} cm"


def table_markdown(table: list[dict], threshold: float) -> str:
    lines = [f"| object | class | n | success (< {threshold * 100:g} cm) | median error | p90 error | max error | behaviour as expected | clipped | refused |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for t in table:
        lines.append(f"| {t['object']} | {t['class']} | {t['n']} | {t['success']}/{t['n']} ({100 * t['success_rate']:.0f} %) | "
                     f"{_cm(t['median_cm'])} | {_cm(t['p90_cm'])} | {_cm(t['max_cm'])} | {t['behaviour_ok']}/{t['n']} | {t['clipped']} | {t['refused']} |")
    return "\n".join(lines)


def rows_markdown(results: list[Result]) -> str:
    lines = ["| demo | object | error | rolled (travel after contact) | behaviour | success | xarm7 std (norm.) | ambiguous | duration | clipping |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        err = "not executed" if r.error is None else f"{r.error * 100:.2f} cm"
        rolled = "–" if r.rolled is None else f"{'yes' if r.rolled else 'no'} ({r.travel_after_contact * 100:.1f} cm)"
        yes = lambda v: "–" if v is None else ("yes" if v else "no")  # noqa: E731
        clip = "none" if not r.clip.samples else f"{r.clip.samples} samples, max {r.clip.max_excess:.3g}"
        lines.append(f"| {r.index} | {r.object} | {err} | {rolled} | {yes(r.behaviour_ok)} | {yes(r.success)} | "
                     f"{r.mean_std_norm:.3f} | {yes(r.ambiguous)} | {r.duration:.2f} s | {clip} |")
    return "\n".join(lines)


def write_outputs(out: Path, outcome: Outcome, ic: ImitateConfig) -> list[Path]:
    """imitation.json always; imitation.md with the table and per-demo rows for --all; for one query
    xarm7.npy / xarm7_std.npy (generated, T x 8) and with --export-rate xarm7_joints.csv."""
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
