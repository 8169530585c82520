"""The model side of imitation: find and load the move model, build its query (object image + effect
observations), generate the xArm 7's action, bring it within the joint limits, and read its playback
duration.

The model's trajectories live on normalised time, and the duration of a move rollout varies (a push
takes as long as its distance, a strike's stroke is learnt). A model trained on a store that records
each rollout's real duration predicts it (cnmp.DurationHead), and that is the playback duration. For
an older model it is read from the generated trajectory itself: a move rollout ends with the arm at
rest for the scenario's fixed `[motion] wait`, so D = wait / (1 - t_rest), where t_rest is when the
generated arm comes to rest.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from affcli.errors import InputError
# the playback duration read from a generated trajectory (and its setting) lives with the move
# scenario, whose `execute` plays any action with it
from affcli.sim.scenarios.move import REST_FRACTION, playback_duration  # noqa: F401 (re-exported)

AGENT = "xarm7"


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
    measured: bool = False  # the model learnt measured joints (Agent.replay then leads them by the control lag)
    # the model's prediction that `action` causes the demo's effect on its object (the feasibility
    # check, query.Predictor.feasibility_many) and its distance, normalised; None: not judged (no
    # threshold in an older checkpoint, or a retrieved action)
    feasible: bool | None = None
    feasibility_distance: float | None = None

    @property
    def refuse(self) -> bool:
        """Not to be executed unless forced: flagged ambiguous, and not predicted to cause the effect.

        The flag says the std is far above a fully conditioned query's. On move that is mostly a cube
        push whose wrist angle follows the cube's yaw, which the query (an image of the object, the
        final displacement) leaves open: one wide answer, not two, and any angle in it pushes the cube.
        The model's own forward check tells the two apart here (docs/imitation.md, "Ambiguous is
        not always two answers"). It does not on roll, where it judges the blurred mean of the UR10's
        two pushes feasible, so `execute --pick` still replaces every flagged answer."""
        return self.ambiguous and self.feasible is not True


# -- the model --------------------------------------------------------------------------------------
def load_predictor(path: Path | None):
    """The move model: `path`, else checkpoints/move, else the newest run trained on a move dataset.
    InputError when it has no xarm7 channel."""
    from affcli import query

    if path is None:
        path = default_checkpoint(Path("checkpoints"))
    pred = query.load(path)
    if AGENT not in pred.channels.traj or "effect" not in pred.channels.traj:
        raise InputError(f"checkpoint {pred.path} has no {AGENT} channel (channels {pred.names}); "
                         "imitation needs a model trained on `affcli collect move`")
    if "object" not in pred.names:
        raise InputError(f"checkpoint {pred.path} has no object channel (channels {pred.names})")
    return pred


def default_checkpoint(root: Path) -> Path:
    """root/move if it holds a checkpoint, else the newest run under root trained on a move dataset."""
    from affcli import checkpoint

    try:
        checkpoint.resolve(root / "move")
        return root / "move"
    except InputError:  # no such run, or one without a checkpoint yet: the newest move run instead
        return checkpoint.newest_run(root, scenario="move")


def check_compatible(predictor, cfg: dict) -> None:
    """The demo must look like the model's data: the same image size and trajectory length."""
    size = tuple(cfg["image_size"])
    if size != tuple(predictor.channels.image_size):
        raise InputError(f"the demos' images are {size}, the model's {tuple(predictor.channels.image_size)}")
    if predictor.channels.effect_dim != 3:
        raise InputError(f"checkpoint {predictor.path}: its effect has {predictor.channels.effect_dim} values per time point, "
                         "a move effect (object displacement) has 3")


# -- the query --------------------------------------------------------------------------------------
def effect_observation(effect: np.ndarray, points: int) -> tuple[np.ndarray, np.ndarray]:
    """(t (k,), y (k, 3)): `points` observations of a demo's effect, evenly spaced and ending at t = 1
    (points = 1: only the final displacement, the paper's condition)."""
    if points < 1:  # a library caller's guard; the command checks it with the others (config.validate)
        raise InputError(f"--effect-points must be ≥ 1, got {points}")
    grid = np.linspace(0.0, 1.0, len(effect))
    t = np.linspace(0.0, 1.0, points + 1)[1:]
    y = np.stack([np.interp(t, grid, effect[:, j]) for j in range(effect.shape[1])], axis=1)
    return t, y


def demo_given(demo, points: int) -> dict:
    """The model's query for a demo: its depth image and `points` observations of its effect."""
    return {"object": demo.depth, "effect": effect_observation(demo.effect, points)}


def describe_given(points: int) -> str:
    """What a demo query conditions on, in words."""
    return "object image + " + ("the final object displacement (t = 1)" if points == 1
                                else f"{points} effect observations ending at t = 1")


# -- joint limits -----------------------------------------------------------------------------------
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


# -- duration ---------------------------------------------------------------------------------------
# -- generation -------------------------------------------------------------------------------------
def generate(predictor, givens: list[dict], cfg: dict, limits=None, duration: str = "auto",
             weights: dict[str, float] | None = None) -> list[Generated]:
    """The xArm action for each `given` (object image + effect observations), in one batched pass:
    mean and std, the mean brought within the joint limits (reported), and its playback duration
    (`duration`: ImitateConfig.duration). `limits`: (lower, upper, names) as `joint_limits()` gives
    them (the default). `weights`: the query's blending weights (None: equal). Then the feasibility
    check (query.Predictor.feasibility_many, two more batched passes): the effect the query asks for
    as the model reads it with the same weights, and each action (within the limits) back into the
    model with the object image: is it predicted to cause that effect (`Generated.feasible`)?"""
    lower, upper, names = joint_limits() if limits is None else limits
    timed = predictor.timed
    if duration == "model" and not timed:
        raise InputError(f"--duration model: checkpoint {predictor.path} does not predict durations (it was trained "
                         "on a store without them, or is a baseline); use --duration rest")
    out = []
    for pred in predictor.predict_many(givens, want=[AGENT], weights=weights, T=predictor.channels.T):  # the dataset's T
        r = pred[AGENT]
        mean = np.asarray(r.mean, dtype=float)
        action, clip = clip_to_limits(mean, lower, upper, names)
        seconds = r.duration if timed and duration != "rest" else playback_duration(action, cfg)
        out.append(Generated(mean, np.asarray(r.std, dtype=float), action, clip, seconds,
                             r.mean_std, r.mean_std_norm, r.threshold, r.ambiguous,
                             predictor.channels.action_channel == "measured"))
    if AGENT in predictor.record.feasibility and all("object" in g for g in givens):
        for g, f in zip(out, predictor.feasibility_many(givens, AGENT, [g.action for g in out], weights=weights)):
            g.feasible, g.feasibility_distance = f.feasible, f.distance
    return out
