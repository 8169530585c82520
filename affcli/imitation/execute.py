"""The simulator side of imitation: rebuild a demo's start state exactly (`move.start_state` with the
stored `object_pose`), play the generated joint trajectory on the simulated xArm 7 with position
control (`Agent.replay`, measured by the same `recorded_rollout` as collection), and score where the
object really ended against where the experimenter left it."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from affcli.imitation.demos import Demo
from affcli.imitation.generate import AGENT, Clip, Generated


@functools.cache
def rolled_threshold() -> float:
    """m of travel after the last hand contact that counts as rolled: the `roll` scenario's rule, its
    `[motion] rolled_threshold`. The move scenario has no such key (a move rollout is judged by
    reaching its target), and imitation calls a motion rolled the way `roll` labels its outcomes."""
    from affcli.sim.scenarios import load_config

    return float(load_config("roll")["motion"]["rolled_threshold"])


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
    # beforehand, the model's prediction that the action causes the demo's effect (Generated.feasible)
    feasible: bool | None = None
    executed: bool = False
    refused: bool = False  # ambiguous, not predicted to cause the effect, and not forced: not executed
    error: float | None = None  # m, final object position vs the demonstrated one (horizontal)
    travel_after_contact: float | None = None  # m
    rolled: bool | None = None
    behaviour_ok: bool | None = None  # rolled if rollable (strike), stayed with the hand if not (push)
    success: bool | None = None  # error < threshold
    demo_final: list[float] | None = None  # m, where the experimenter left the object
    final: list[float] | None = None  # m, where the robot left it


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
    executed: np.ndarray  # (n, 8) measured joints + closure per control tick (the agent's control rate, `Agent.run`'s hz)
    poses: list  # per tick (position, quaternion) of the object, when traced


def run_execution(world, agents, demo: Demo, action: np.ndarray, duration: float, trace: bool = False,
                  measured: bool = False) -> Execution:
    """Rebuild the demo's start state and play `action` ((T, 8), within the joint limits) over
    `duration` s on the simulated xArm 7 with position control (real physics), measured by the same
    `recorded_rollout` as a collected move rollout. `agents`: an AgentFactory of `world`. `measured`:
    the action is a measured recording, not the controller's targets (Agent.replay)."""
    from affcli.sim.scenarios.move import start_state
    from affcli.sim.scenarios.pushing import recorded_rollout

    body, start = start_state(world, {"name": demo.object, **demo.params}, demo.pose)
    hooks = [PoseTrace(world.p, world.cid, body)] if trace else []
    rec, _, executed = recorded_rollout(agents.load, AGENT, body, start,
                                        lambda agent: agent.replay(action, duration, measured), hooks)
    agents.release()
    travel = rec.travel_after_contact() if rec.last_contact is not None else 0.0
    return Execution(start, rec.position(), travel, executed, hooks[0].poses if trace else [])


def score(r: Result, demo: Demo, ex: Execution, threshold: float) -> None:
    """Fill `r` from an execution: the horizontal error of the object's real final position against
    the demonstrated one (the demo's start + its final displacement), success (error < threshold),
    and the behaviour (a rollable object, struck, should roll; a pushed one should not)."""
    demo_final = ex.start + demo.effect[-1]
    r.executed = True
    r.error = float(np.linalg.norm(ex.final[:2] - demo_final[:2]))
    r.travel_after_contact = ex.travel_after_contact
    r.rolled = ex.travel_after_contact > rolled_threshold()
    r.behaviour_ok = r.rolled == (demo.kind == "strike")
    r.success = r.error < threshold
    r.demo_final = [float(v) for v in demo_final]
    r.final = [float(v) for v in ex.final]


def execute_all(chosen: list[Demo | None], gens: list[Generated], *, execute: bool, force: bool, threshold: float,
                trace: bool = False, progress=None) -> tuple[list[Result], list[Execution | None]]:
    """Execute each generated action (unless it must be refused, `Generated.refuse`, and is not forced)
    and score it, in one simulated world; (results, executions). `chosen`: the demos ([None] for a
    query from files, which is never executed); `trace`: record the object's poses for a video."""
    world = agents = None
    results: list[Result] = []
    executions: list[Execution | None] = [None] * len(chosen)
    try:
        for k, (demo, g) in enumerate(zip(chosen, gens)):
            r = Result(None if demo is None else demo.index, None if demo is None else demo.object,
                       None if demo is None else demo.kind, g.mean_std, g.mean_std_norm, g.threshold, g.ambiguous,
                       g.duration, g.clip, g.feasible)
            if execute and g.refuse and not force:
                r.refused = True
            elif execute:
                if world is None:
                    from affcli.sim.control import AgentFactory
                    from affcli.sim.world import World

                    world = World()
                    agents = AgentFactory(world)
                executions[k] = run_execution(world, agents, demo, g.action, g.duration, trace=trace, measured=g.measured)
                score(r, demo, executions[k], threshold)
            results.append(r)
            if progress is not None:
                progress(k + 1, len(chosen))
    finally:
        if world is not None:
            world.close()
    return results, executions
