"""`affcli.imitation` in pieces, without a model or a dataset: clipping a generated action to the
xArm 7's joint limits, the playback duration read from a trajectory on normalised time (and the
control ticks it becomes when executed), and the argument checks."""

import inspect
import math
from copy import deepcopy
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from affcli.errors import InputError
from affcli.imitation import (AGENT, Demo, ImitateConfig, clip_to_limits, generate, joint_limits, playback_duration,
                              run_execution, validate)
from affcli.sim.scenarios import load_config

T = 100  # the move scenario's trajectory length (move.toml `T`)


@pytest.fixture(scope="module")
def cfg():
    return load_config("move")


@pytest.fixture(scope="module")
def limits():
    return joint_limits()


def _home(T: int = T) -> np.ndarray:
    """(T, 8) the xArm 7 resting at home with the gripper closed (as a move action keeps it)."""
    from affcli.sim.robots import get_agent

    return np.tile([*get_agent(AGENT).home, 1.0], (T, 1))


# -- clipping ---------------------------------------------------------------------------------------
def test_joint_limits_are_the_models_plus_the_closure(limits):
    lower, upper, names = limits
    assert lower.shape == upper.shape == (8,) and len(names) == 8
    assert names[-1] == "gripper_closure" and (lower[-1], upper[-1]) == (0.0, 1.0)
    assert np.all(lower < upper)
    home = _home(1)[0]
    assert np.all((home >= lower) & (home <= upper))  # the arm starts within its limits


def test_values_beyond_the_limits_are_clipped_and_the_rest_untouched(limits):
    lower, upper, names = limits
    q = _home()
    q[10:15, 1] = upper[1] + 0.2  # joint2 above its upper limit in 5 samples
    q[30, 5] = lower[5] - 0.05  # joint6 below its lower limit in 1 sample
    q[30, 2] = upper[2] + 0.01  # joint3 too, in the same sample
    clipped, clip = clip_to_limits(q, lower, upper, names)
    assert np.all(clipped[10:15, 1] == upper[1]) and clipped[30, 5] == lower[5] and clipped[30, 2] == upper[2]
    outside = np.zeros_like(q, dtype=bool)
    outside[10:15, 1] = outside[30, 5] = outside[30, 2] = True
    np.testing.assert_array_equal(clipped[~outside], q[~outside])  # inside the limits: bit for bit
    assert (clip.samples, clip.values) == (6, 7)
    assert clip.joints == {names[1]: pytest.approx(0.2), names[2]: pytest.approx(0.01), names[5]: pytest.approx(0.05)}
    assert clip.max_excess == pytest.approx(0.2)
    assert (clip.closure_samples, clip.closure_excess) == (0, 0.0)
    text = clip.describe(T)
    assert text.startswith(f"clipped 7 arm joint values in 6 of {T} samples to the joint limits")
    assert f"{names[1]} by up to 0.2 rad" in text and "gripper" not in text


def test_the_gripper_closure_is_clipped_into_0_1_and_counted_apart(limits):
    lower, upper, names = limits
    q = _home()
    q[:, -1] = 1.003  # the model's noise around "closed"
    q[:5, -1] = -0.02  # and a little below "open"
    clipped, clip = clip_to_limits(q, lower, upper, names)
    assert np.all(clipped[5:, -1] == 1.0) and np.all(clipped[:5, -1] == 0.0)
    np.testing.assert_array_equal(clipped[:, :-1], q[:, :-1])
    # not an arm joint: no clipped arm samples, no joint entry, only the closure count
    assert (clip.samples, clip.values, clip.max_excess, clip.joints) == (0, 0, 0.0, {})
    assert clip.closure_samples == T and clip.closure_excess == pytest.approx(0.02)
    assert clip.describe(T) == f"arm joints within their limits; gripper closure clipped into [0, 1] in {T} samples (by up to 0.02)"


def test_an_action_within_the_limits_is_reported_as_such(limits):
    clipped, clip = clip_to_limits(_home(), *limits)
    np.testing.assert_array_equal(clipped, _home())
    assert clip.samples == clip.values == clip.closure_samples == 0 and clip.describe(T) == "arm joints within their limits"


def test_generate_executes_the_clipped_mean_and_keeps_the_raw_one(cfg, limits):
    """`generate` with a stand-in model: the action (what is executed or exported) is the mean within
    the limits it is given, the mean itself is kept as predicted, and the duration is the action's."""
    lower, upper, names = limits
    mean = _ramp(6.0, cfg)
    mean[40:45, 0] = upper[0] + 0.3
    r = SimpleNamespace(mean=mean, std=np.full_like(mean, 0.01), mean_std=0.01, mean_std_norm=0.1, threshold=0.5, ambiguous=False)
    # a checkpoint without a feasibility threshold (an older run): the action is not judged
    model = SimpleNamespace(timed=False, channels=SimpleNamespace(T=T, action_channel="commanded"), record=SimpleNamespace(feasibility={}),
                            predict_many=lambda givens, want, weights, T: [{AGENT: r} for _ in givens])
    (g,) = generate(model, [{}], cfg, limits=limits)
    np.testing.assert_array_equal(g.mean, mean)
    assert np.all(g.action[40:45, 0] == upper[0]) and g.clip.samples == 5 and list(g.clip.joints) == [names[0]]
    assert g.duration == playback_duration(g.action, cfg)
    assert g.feasible is None and not g.refuse


def test_an_ambiguous_action_is_refused_unless_predicted_to_cause_the_effect():
    from affcli.imitation import Clip, Generated

    def gen(ambiguous, feasible):
        q = np.zeros((T, 8))
        return Generated(q, q, q, Clip(), 1.0, 0.0, 0.0, 0.1, ambiguous, feasible=feasible)

    assert [gen(True, f).refuse for f in (True, False, None)] == [False, True, True]  # unjudged: refused, as before
    assert not any(gen(False, f).refuse for f in (True, False, None))  # not ambiguous: never refused


# -- playback duration ------------------------------------------------------------------------------
def _ramp(duration: float, cfg: dict, joint: int = 6, change: float = 0.5) -> np.ndarray:
    """(T, 8) on normalised time: from home, `joint` moves at constant speed by `change` rad and then
    rests for the scenario's [motion] wait, as a move rollout of `duration` s ends."""
    t_rest = 1.0 - cfg["motion"]["wait"] / duration
    q = _home()
    s = np.linspace(0.0, 1.0, T)
    q[:, joint] += change * np.minimum(s / t_rest, 1.0)
    return q


@pytest.mark.parametrize("duration", [4.5, 5.0, 6.0, 8.0, 11.0, 12.0])
def test_duration_is_the_scenarios_wait_over_the_resting_share(cfg, duration):
    """D = wait / (1 - t_rest): played over D, the arm rests at the end for the scenario's `wait`, to
    within the estimator's resolution of one sample (D / (T - 1) s; the rest is interpolated between
    samples). D itself is then right to within a sample's share of the rest, 1-2 % here."""
    wait = cfg["motion"]["wait"]
    got = playback_duration(_ramp(duration, cfg), cfg)
    rest = got * wait / duration  # s the arm is still when the trajectory is played over `got`
    assert abs(rest - wait) <= got / (T - 1)


def test_duration_follows_the_configs_timing_not_a_copy_of_it(cfg):
    longer = deepcopy(cfg)
    longer["motion"]["wait"] = 2 * cfg["motion"]["wait"]
    q = _ramp(6.0, cfg)  # rests for the last 2.5/6 of the rollout: 5 s of it with a 5 s wait
    assert playback_duration(q, longer) == pytest.approx(2 * playback_duration(q, cfg), rel=1e-9)


def test_duration_ignores_the_gripper_closure(cfg):
    q = _ramp(6.0, cfg)
    noisy = q.copy()
    noisy[:, -1] = np.linspace(0.0, 1.0, T)  # a closure that never rests
    assert playback_duration(noisy, cfg) == playback_duration(q, cfg)


def test_duration_is_bounded_by_the_shortest_and_twice_the_longest_rollout(cfg):
    m = cfg["motion"]
    fixed = m["approach"] + m["descend"] + m["wait"]
    shortest = fixed + min(m["calibration_strokes"])
    longest = fixed + (max(cfg["targets"]["distance"]) + m["standoff"]) / m["push_speed"]
    never_rests = _home()
    never_rests[:, 6] += np.linspace(0.0, 0.5, T)
    assert playback_duration(never_rests, cfg) == pytest.approx(2.0 * longest)
    rests_at_once = _home()
    rests_at_once[1:, 6] += 0.5
    assert playback_duration(rests_at_once, cfg) == pytest.approx(shortest)
    assert playback_duration(_home(), cfg) == pytest.approx(shortest)  # no motion at all


def test_execution_plays_the_duration_in_control_ticks_and_rests_for_the_wait(cfg):
    """Executed (real physics, from a start state built as a demo's), a generated trajectory of
    duration D becomes round(D * hz) control ticks at the agent's control rate, and the arm is still
    for the scenario's `wait` at the end (up to the estimator's resolution and the position lag)."""
    from affcli.sim.control import Agent, AgentFactory
    from affcli.sim.scenarios.common import object_start
    from affcli.sim.world import World

    hz = inspect.signature(Agent.run).parameters["hz"].default
    obj = cfg["objects"][0]
    pos, yaw = object_start(cfg, np.random.default_rng(0), obj)
    demo = Demo(0, obj["name"], {k: v for k, v in obj.items() if k not in ("name", "split")}, np.array([*pos, yaw]),
                np.zeros(tuple(cfg["image_size"])), np.zeros((T, 3)))
    q = _ramp(6.0, cfg, joint=6, change=0.5)  # the wrist turns in place: nothing is touched
    duration = playback_duration(q, cfg)
    with World() as world:
        ex = run_execution(world, AgentFactory(world), demo, q, duration, trace=True)
    assert len(ex.executed) == len(ex.poses) == round(duration * hz)
    moving = np.flatnonzero(np.abs(ex.executed[:, 6] - ex.executed[-1, 6]) > 1e-3)
    rest_s = (len(ex.executed) - 1 - moving[-1]) / hz
    # one sample of the estimator (D / (T - 1) s) + the position control's lag (dt / gain, 42 ms)
    assert rest_s == pytest.approx(cfg["motion"]["wait"], abs=duration / (T - 1) + 0.05)
    assert ex.travel_after_contact < 1e-3 and np.linalg.norm(ex.final - ex.start) < 1e-3


# -- scoring ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("travel,kind,rolled,ok", [(0.02, "push", False, True), (0.05, "push", True, False),
                                                    (0.05, "strike", True, True), (0.02, "strike", False, False)])
def test_rolled_is_the_roll_scenarios_rule(travel, kind, rolled, ok):
    """Behaviour: the object rolled if it travelled more than `roll`'s [motion] rolled_threshold after
    the last contact; a struck (rollable) object should, a pushed one should not."""
    import affcli.imitation as im
    from affcli.imitation import Clip, Execution, Result, score

    assert im.ROLLED == load_config("roll")["motion"]["rolled_threshold"]
    demo = Demo(3, "x", {"action": kind}, np.zeros(4), np.zeros((2, 2)), np.array([[0.0, 0, 0], [0.10, 0.0, 0.0]]))
    r = Result(3, "x", kind, 0.1, 0.1, None, False, 5.0, Clip())
    score(r, demo, Execution(np.array([1.0, 2.0, 0.03]), np.array([1.12, 2.0, 0.03]), travel, np.zeros((1, 8)), []), 0.03)
    assert r.executed and r.error == pytest.approx(0.02) and r.success  # 2 cm off the demonstrated end
    assert (r.rolled, r.behaviour_ok) == (rolled, ok)
    assert r.demo_final == pytest.approx([1.1, 2.0, 0.03]) and r.final == pytest.approx([1.12, 2.0, 0.03])


# -- argument checks --------------------------------------------------------------------------------
DEMO = Path(__file__)  # an existing path: the demo store's existence is checked last, the rest first
BAD = [
    (dict(), "give either --demo"),
    (dict(object_path=Path("o.png")), "without --demo, give both"),
    (dict(object_path=Path("o.png"), effect_path=Path("e.npz"), execute=True), "start state"),
    (dict(demo=DEMO, all=True, index=1), "not both"),
    (dict(object_path=Path("o.png"), effect_path=Path("e.npz"), index=1), "select demos of a --demo store"),
    (dict(demo=DEMO, all=True, video=Path("v.mp4")), "--video shows one demo"),
    (dict(demo=DEMO, all=True, export_rate=10.0), "--export-rate exports one trajectory"),
    (dict(demo=DEMO, video=Path("v.mp4"), execute=False), "needs --demo and execution"),
    (dict(demo=DEMO, export_rate=-1.0, out=Path("o")), "positive rate in Hz, got -1.0"),
    (dict(demo=DEMO, export_rate=math.inf, out=Path("o")), "positive rate in Hz, got inf"),
    (dict(demo=DEMO, export_rate=10.0), "give --out DIR"),
    (dict(demo=DEMO, threshold=0.0), "positive distance, got 0 cm"),
    (dict(demo=DEMO, threshold=math.nan), "positive distance"),
    (dict(demo=DEMO, video=Path("v.mp4"), video_fps=0), "--video-fps must be ≥ 1"),
    (dict(demo=DEMO, effect_points=0), "--effect-points must be ≥ 1"),
    (dict(demo=DEMO, video=Path("v.avi")), "ending in .mp4"),
    (dict(demo=Path("/nonexistent/demos.zarr")), "does not exist"),
]


@pytest.mark.parametrize("kw,message", BAD, ids=[m for _, m in BAD])
def test_each_bad_combination_is_one_line(kw, message):
    with pytest.raises(InputError) as err:
        validate(ImitateConfig(**kw))
    assert message in str(err.value) and "\n" not in str(err.value)


def test_good_arguments_pass():
    validate(ImitateConfig(demo=DEMO, index=3, video=Path("v.MP4"), out=Path("o"), export_rate=100.0))
    validate(ImitateConfig(object_path=Path("o.png"), effect_path=Path("e.npz"), execute=False))
    assert ImitateConfig(demo=DEMO).executes and not ImitateConfig(object_path=Path("o.png")).executes
    assert not ImitateConfig(demo=DEMO, execute=False).executes
