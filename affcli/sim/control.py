"""Driving an agent in a World: loading, IK, arm motion and gripper closure, and joint recording.

IK runs in a second, kinematics-only PyBullet client holding the robot's chain from its base to the TCP,
so that resetting joints between IK iterations (which is what makes PyBullet's damped-least-squares IK
converge accurately) never disturbs the physics of the rollout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from affcli.errors import ConfigError
from affcli.sim.contact import mean
from affcli.sim.quiet import c_stdout_silenced
from affcli.sim.robots import AgentSpec
from affcli.sim.urdf import chain_urdf, composed_urdf
from affcli.sim.world import World


# PyBullet's default position gain for POSITION_CONTROL (Agent._command leaves it): the joint velocity
# becomes POSITION_GAIN * (target - q) / dt, a first-order lag with time constant dt / POSITION_GAIN
POSITION_GAIN = 0.1
# self-locking (worm-driven) fingers: pushed open by more than BACKDRIVE_TOL (rad or m) past the angle
# reached, a finger is held there with HOLD_FACTOR x the motor's force (the gear's holding torque);
# driving it closed never uses more than the motor's force, which is what bounds the grip
BACKDRIVE_TOL = 2e-3
HOLD_FACTOR = 10.0
# control ticks per second: one action (and effect) sample is recorded per tick, so a rollout of n
# samples lasted n / CONTROL_HZ seconds (the store's `duration`)
CONTROL_HZ = 60.0


@dataclass
class _Joint:
    index: int
    lower: float
    upper: float
    effort: float
    velocity: float
    fixed: bool


def _joint_table(p, body: int, cid: int) -> tuple[dict[str, _Joint], dict[str, int]]:
    joints, links = {}, {}
    for j in range(p.getNumJoints(body, physicsClientId=cid)):
        info = p.getJointInfo(body, j, physicsClientId=cid)
        name, jtype = info[1].decode(), info[2]
        links[info[12].decode()] = j
        joints[name] = _Joint(j, info[8], info[9], info[10], info[11], jtype == p.JOINT_FIXED)
    return joints, links


class IKSolver:
    """Iterative IK for one agent, in its own DIRECT client.

    The client holds only the chain of links from the base to the TCP (urdf.chain_urdf), not the whole
    robot: the other branches (fingers, Baxter's left arm and head) cannot move the TCP, and PyBullet's
    IK costs time with every link and joint of the body (2-4x less for the UR10, KUKA and Baxter). The
    solutions are the same to the bit: those joints' Jacobian columns are exactly zero, so they add
    nothing to the damped least-squares sums, and their rest value 0 lies within their limits, so the
    full model's limit check and null-space term never involved them either (tests/test_robots.py
    compares both models). `urdf` replaces the model (that comparison)."""

    def __init__(self, spec: AgentSpec, base_xyz, base_quat, urdf: str | None = None) -> None:
        from affcli.sim.quiet import import_pybullet

        urdf = urdf or str(chain_urdf(spec.composition, spec.tcp_link))
        self.p = p = import_pybullet()
        with c_stdout_silenced():
            self.cid = p.connect(p.DIRECT)
            self.body = p.loadURDF(urdf, base_xyz, base_quat, useFixedBase=True, physicsClientId=self.cid)
        joints, links = _joint_table(p, self.body, self.cid)
        # calculateInverseKinematics returns one value per movable joint, in joint-index order
        self.movable = [n for n, j in sorted(joints.items(), key=lambda kv: kv[1].index) if not j.fixed]
        self.arm_pos = [self.movable.index(n) for n in spec.arm_joints]  # positions in the IK output vector
        self.joints = joints
        self._movable_idx = [joints[n].index for n in self.movable]
        self.tcp = links[spec.tcp_link]
        self.lower = [joints[n].lower for n in self.movable]
        self.upper = [joints[n].upper for n in self.movable]
        self.ranges = [max(u - l, 1e-3) for l, u in zip(self.lower, self.upper)]
        self.rest = [0.0] * len(self.movable)
        for n, v in zip(spec.arm_joints, spec.home):
            self.rest[self.movable.index(n)] = v
        self.spec = spec

    def _set(self, q_full) -> None:
        self.p.resetJointStatesMultiDof(self.body, self._movable_idx, [[float(v)] for v in q_full], physicsClientId=self.cid)

    def fk(self, q_arm) -> tuple[np.ndarray, np.ndarray]:
        q = list(self.rest)
        for k, v in zip(self.arm_pos, q_arm):
            q[k] = v
        self._set(q)
        st = self.p.getLinkState(self.body, self.tcp, computeForwardKinematics=True, physicsClientId=self.cid)
        return np.array(st[4]), np.array(st[5])

    def _iterate(self, pos, quat, q_start, null_space: bool, iters: int, tol: float) -> tuple[list[float], float]:
        p = self.p
        self._set(q_start)
        kw = dict(lowerLimits=self.lower, upperLimits=self.upper, jointRanges=self.ranges, restPoses=self.rest) if null_space else {}
        sol, err = list(q_start), math.inf
        for _ in range(iters):
            sol = list(p.calculateInverseKinematics(
                self.body, self.tcp, list(pos), list(quat), maxNumIterations=100, residualThreshold=1e-7,
                physicsClientId=self.cid, **kw,
            ))
            self._set(sol)  # the reset between calls: the next call linearises at the new solution
            st = p.getLinkState(self.body, self.tcp, computeForwardKinematics=True, physicsClientId=self.cid)
            err = float(np.linalg.norm(np.array(st[4]) - np.asarray(pos))) + 0.1 * (1.0 - abs(float(np.dot(st[5], quat))))
            if err < tol:
                break
        return sol, err

    def _in_limits(self, q) -> bool:
        return all(l - 1e-9 <= v <= u + 1e-9 for v, l, u in zip(q, self.lower, self.upper))

    def solve(self, pos, quat, seed_arm, iters: int = 20, tol: float = 2e-5) -> tuple[np.ndarray, float]:
        """Arm joint angles reaching (pos, quat) from `seed_arm`; returns (q_arm, position error m).

        Plain damped least squares from the seed first: it converges exactly and stays close to the
        seed (continuity along a path). Only if that leaves the joint limits, the null-space variant
        (which pulls towards the home pose and respects limits, at some loss of accuracy) is used."""
        q0 = list(self.rest)
        for k, v in zip(self.arm_pos, seed_arm):
            q0[k] = v
        sol, _ = self._iterate(pos, quat, q0, False, iters, tol)
        if not self._in_limits(sol):
            sol, _ = self._iterate(pos, quat, [min(max(v, l), u) for v, l, u in zip(sol, self.lower, self.upper)], True, iters, tol)
            sol = [min(max(v, l), u) for v, l, u in zip(sol, self.lower, self.upper)]
        q_arm = np.array([sol[k] for k in self.arm_pos])
        pos_now, _ = self.fk(q_arm)
        return q_arm, float(np.linalg.norm(pos_now - np.asarray(pos)))

    def close(self) -> None:
        if self.p.isConnected(self.cid):
            self.p.disconnect(self.cid)


class Agent:
    """An agent loaded into a World, with a position-controlled arm and gripper, and a recorder."""

    def __init__(self, world: World, spec: AgentSpec, ik: IKSolver | None = None) -> None:
        self.world, self.spec = world, spec
        p = self.p = world.p
        self.urdf = str(composed_urdf(spec.composition))
        base_quat = p.getQuaternionFromEuler([0, 0, spec.base_yaw])
        self.body = world.load_urdf(self.urdf, spec.base_xyz, base_quat, fixed=True, flags=p.URDF_USE_INERTIA_FROM_FILE)
        self.joints, self.links = _joint_table(p, self.body, world.cid)
        missing = [n for n in (*spec.arm_joints, *spec.gripper.drive, *spec.gripper.hold) if n not in self.joints]
        if missing or spec.tcp_link not in self.links:
            raise ConfigError(f"agent {spec.name}: model lacks joints/links {missing or [spec.tcp_link]}")
        self.arm_idx = [self.joints[n].index for n in spec.arm_joints]
        self.arm_force = [self.joints[n].effort * spec.effort_scale for n in spec.arm_joints]
        self.lower = np.array([self.joints[n].lower for n in spec.arm_joints])
        self.upper = np.array([self.joints[n].upper for n in spec.arm_joints])
        self.grip_names = list(spec.gripper.drive)
        self.grip_idx = [self.joints[n].index for n in self.grip_names]
        self.grip_open = np.array([spec.gripper.drive[n][0] for n in self.grip_names])
        self.grip_closed = np.array([spec.gripper.drive[n][1] for n in self.grip_names])
        self.tcp = self.links[spec.tcp_link]
        self.pad_links = {self.links[n] for n in spec.gripper.pads if n in self.links}
        self.ik = ik or IKSolver(spec, spec.base_xyz, base_quat)
        self._owns_ik = ik is None
        self.closure_cmd = 0.0
        self.grip_lock = np.full(len(self.grip_idx), np.nan)  # self-locking fingers: most closed angle reached
        self._grip_span = self.grip_closed - self.grip_open
        self._closing_sign = np.sign(self._grip_span)  # +1 where closing raises the angle
        self._grip_force = np.array(spec.gripper.forces())
        self._sampled_idx = self.arm_idx + self.grip_idx  # one joint-state read per action sample
        self._sent = [b"", b""]  # the last arm and finger commands sent (_command)
        self._self_locking = spec.gripper.self_locking
        # the plan (what the rollout's script asks for: the recorded "commanded" action) and the
        # controller's target (the plan shifted by `offset`, which a guarded move that stopped sets to
        # where the arm was held: the rest of the plan then runs from there, as an arm's controller
        # keeps a blocked motion's remaining path relative to where it stopped)
        self.q_plan = np.array(spec.home, dtype=float)
        self.q_cmd = self.q_plan.copy()
        self.offset = np.zeros(len(self.arm_idx))
        self.reset_pose(spec.home, 0.0)
        # one action sample (dof,) per control tick, twice: what the controller was told (joint
        # targets + closure command: the paper's action, the same whatever the object does) and what
        # the arm did (measured joints + closure: sags under load, stops on an object)
        self.commanded: list[np.ndarray] = []
        self.recording: list[np.ndarray] = []  # measured
        self.tick_hooks: list = []  # callables run after every control tick (effect recorders)
        self.substep_hooks: list = []  # callables run after every physics step (sensor filters)

    # -- state -----------------------------------------------------------------------------------
    def reset_pose(self, q_arm, closure: float) -> None:
        """Teleport to a configuration (only before a rollout starts), and hold it."""
        p, cid = self.p, self.world.cid
        for i, v in zip(self.arm_idx, q_arm):
            p.resetJointState(self.body, i, float(v), physicsClientId=cid)
        for n, v in self.spec.hold_joints.items():
            if n in self.joints:
                p.resetJointState(self.body, self.joints[n].index, v, physicsClientId=cid)
        for n, v in self.spec.gripper.hold.items():
            p.resetJointState(self.body, self.joints[n].index, v, physicsClientId=cid)
        g = self.grip_open + closure * self._grip_span
        for i, v in zip(self.grip_idx, g):
            p.resetJointState(self.body, i, float(v), physicsClientId=cid)
        self.q_plan = np.asarray(q_arm, dtype=float)
        self.q_cmd = self.q_plan.copy()
        self.offset = np.zeros(len(self.arm_idx))
        self.closure_cmd = closure
        self._hold_others()
        self._command()

    def _hold_others(self) -> None:
        p, cid = self.p, self.world.cid
        held = {**self.spec.hold_joints, **self.spec.gripper.hold}
        idx = [self.joints[n].index for n in held if n in self.joints]
        if idx:
            p.setJointMotorControlArray(
                self.body, idx, p.POSITION_CONTROL, targetPositions=[held[n] for n in held if n in self.joints],
                forces=[max(self.joints[n].effort, 5.0) for n in held if n in self.joints], physicsClientId=cid,
            )

    def _command(self, g: np.ndarray | None = None) -> None:
        """Send the arm's target q_cmd and the fingers' target `g` (default: that of closure_cmd).

        A command equal (to the bit) to the last one sent is not sent again: in PyBullet a position
        command only sets the motors' targets, gains and force limits, so repeating it changes nothing."""
        p, cid = self.p, self.world.cid
        arm = self.q_cmd.tobytes()
        if arm != self._sent[0]:
            p.setJointMotorControlArray(
                self.body, self.arm_idx, p.POSITION_CONTROL, targetPositions=self.q_cmd.tolist(), forces=self.arm_force,
                physicsClientId=cid,
            )
            self._sent[0] = arm
        if g is None:
            g = self.grip_open + self.closure_cmd * self._grip_span
        force = self._grip_force
        if self._self_locking:  # (no other fingers ever lock)
            locked = ~np.isnan(self.grip_lock)
            if locked.any():
                # a worm-driven finger pushed open past the angle it had reached is held there (the gear
                # does not back-drive); otherwise it keeps closing with no more than the motor's force
                back = locked & ((self.grip_lock - self._finger_q()) * self._closing_sign > BACKDRIVE_TOL)
                g = np.where(back, self.grip_lock, g)
                force = np.where(back, HOLD_FACTOR * force, force)
        fingers = g.tobytes() + force.tobytes()
        if fingers != self._sent[1]:
            p.setJointMotorControlArray(
                self.body, self.grip_idx, p.POSITION_CONTROL, targetPositions=g.tolist(), forces=force.tolist(),
                physicsClientId=cid,
            )
            self._sent[1] = fingers

    def _finger_q(self) -> np.ndarray:
        st = self.p.getJointStates(self.body, self.grip_idx, physicsClientId=self.world.cid)
        return np.array([s[0] for s in st])

    def _update_locks(self, closing: bool) -> None:
        """Self-locking fingers: while closing, each driven joint's lock is the most closed angle it
        has reached (a ratchet; _command holds a finger there against the object pushing back).
        Opening releases the locks."""
        if not self._self_locking:
            return
        if not closing:
            self.grip_lock[:] = np.nan
            return
        q = self._finger_q()
        ahead = np.isnan(self.grip_lock) | ((q - self.grip_lock) * self._closing_sign > 0)
        self.grip_lock = np.where(ahead, q, self.grip_lock)

    def arm_q(self) -> np.ndarray:
        st = self.p.getJointStates(self.body, self.arm_idx, physicsClientId=self.world.cid)
        return np.array([s[0] for s in st])

    def closure(self) -> float:
        """Measured gripper closure in [0, 1] (mean over driven finger joints)."""
        return self._closure_of(self._finger_q())

    def _closure_of(self, finger_q: np.ndarray) -> float:
        return min(max(mean((finger_q - self.grip_open) / self._grip_span), 0.0), 1.0)

    def action_sample(self) -> np.ndarray:
        """Measured arm joints + closure (dof,): arm and fingers read in one call."""
        st = self.p.getJointStates(self.body, self._sampled_idx, physicsClientId=self.world.cid)
        q, n = np.array([s[0] for s in st]), len(self.arm_idx)
        return np.concatenate((q[:n], [self._closure_of(q[n:])]))

    def command_sample(self) -> np.ndarray:
        return np.concatenate((self.q_plan, [self.closure_cmd]))

    def recorded_actions(self) -> tuple[np.ndarray, np.ndarray]:
        """(commanded, measured), each (n, dof): the two recordings of this rollout's action."""
        return np.array(self.commanded), np.array(self.recording)

    def clear_recording(self) -> None:
        self.commanded.clear()
        self.recording.clear()

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        st = self.p.getLinkState(self.body, self.tcp, computeForwardKinematics=True, physicsClientId=self.world.cid)
        return np.array(st[4]), np.array(st[5])

    def pad_contacts(self, other: int) -> set[int]:
        """Links of the gripper's pads in contact with body `other`."""
        cps = self.p.getContactPoints(self.body, other, physicsClientId=self.world.cid)
        return {c[3] for c in cps if c[3] in self.pad_links}

    # -- motion ------------------------------------------------------------------------------------
    def plan_line(self, pos_to, quat_to, n: int, pos_from=None, quat_from=None, smooth: bool = True) -> np.ndarray:
        """Joint waypoints (n, dof_arm) of the plan along a straight Cartesian segment (from the plan's
        current pose), IK seeded along the path. `smooth`: cosine time profile (rest to rest);
        otherwise constant Cartesian speed."""
        p = self.p
        if pos_from is None:
            pos_from, quat_from = self.ik.fk(self.q_plan)
        out, seed = [], self.q_plan.copy()
        for k in range(1, n + 1):
            s = k / n
            if smooth:
                s = 0.5 - 0.5 * math.cos(math.pi * s)
            pos = (1 - s) * np.asarray(pos_from) + s * np.asarray(pos_to)
            quat = p.getQuaternionSlerp(quat_from, quat_to, s)
            seed, _ = self.ik.solve(pos, quat, seed)
            out.append(seed)
        return np.array(out)

    def run(self, q_path: np.ndarray | None, closure_to: float | None, duration: float, hz: float = CONTROL_HZ, guard=None,
            closure_path: np.ndarray | None = None, reflex: bool = False) -> None:
        """Follow `q_path` (waypoints spread evenly over `duration`) while ramping the gripper closure
        to `closure_to`, or, with `closure_path` ((n,) one closure per waypoint), following it like the
        joints (replaying a recorded or generated action). Targets are interpolated at every physics
        step (240 Hz); one action sample is recorded per control tick (`hz`), both the plan and the
        measured state. `guard(agent)` is checked after every physics step and may return True to stop
        the arm where it is (a guarded move): the plan goes on to its end, the arm stays held, and
        the following motions run shifted by where it was held (`offset`). `reflex`: q_path is a path
        of offsets from the plan, which holds still (Agent.retreat)."""
        world = self.world
        sub = max(1, int(round(1.0 / (hz * world.dt))))
        steps = max(1, int(round(duration * hz))) * sub
        c0 = self.closure_cmd
        # every step's targets at once (numpy, elementwise: the same arithmetic as one step at a time,
        # so the same bits): the plan, the offset (reflex), the arm's command and the closure command
        s = np.arange(1, steps + 1) / steps
        plans = offsets = cmds = closures = None
        if q_path is not None:
            q_path = np.asarray(q_path, dtype=float)
            pos = s * (len(q_path) - 1)
            i = np.floor(pos).astype(int)
            j = np.minimum(i + 1, len(q_path) - 1)
            w = pos - i
            mix = (1 - w)[:, None] * q_path[i] + w[:, None] * q_path[j]
            if reflex:
                offsets = mix
                cmds = np.clip(self.q_plan + offsets, self.lower, self.upper)
            else:
                plans = np.clip(mix, self.lower, self.upper)
                cmds = np.clip(plans + self.offset, self.lower, self.upper)
            if closure_path is not None:
                c = np.asarray(closure_path, dtype=float)
                closures = np.clip((1 - w) * c[i] + w * c[j], 0.0, 1.0)
        if closure_to is not None:
            closures = c0 + s * (closure_to - c0)
        # the fingers' targets: one per step, or the same all along
        fingers = self.grip_open + (self.closure_cmd if closures is None else closures[:, None]) * self._grip_span
        stopped = False
        for k in range(steps):
            if plans is not None:
                self.q_plan = plans[k]
            if offsets is not None:
                self.offset = offsets[k]
            if cmds is not None and not stopped:
                self.q_cmd = cmds[k]
            if closures is not None:
                self.closure_cmd = float(closures[k])
            if closure_to is not None:
                self._update_locks(closing=closure_to > c0)
            self._command(fingers if closures is None else fingers[k])
            world.step(1)
            for hook in self.substep_hooks:
                hook()
            if guard is not None and not stopped and guard(self):
                stopped = True
                self.q_cmd = self.arm_q()  # hold where the guard tripped
                self._command()
            if (k + 1) % sub == 0:
                self.commanded.append(self.command_sample())
                self.recording.append(self.action_sample())
                for hook in self.tick_hooks:
                    hook()
        if stopped:
            self.offset = self.q_cmd - self.q_plan

    def retreat(self, shift, duration: float) -> None:
        """A reflex of the controller, not part of the plan: move the arm by the Cartesian `shift` (m)
        from where it is held, over `duration` s, while the plan stays where it is (so the recorded
        commanded action holds still); the following motions keep the new offset."""
        pos, quat = self.ik.fk(self.q_cmd)
        goal, _ = self.ik.solve(np.asarray(pos) + np.asarray(shift), quat, self.q_cmd)
        self.run(np.linspace(self.q_cmd - self.q_plan, goal - self.q_plan, 20), None, duration, reflex=True)

    def replay(self, action: np.ndarray, duration: float, measured: bool = False, guard=None) -> None:
        """Follow a recorded or generated action ((n, dof): arm joints + gripper closure, evenly spread
        over `duration` s). A commanded action is played as it is: the controller's targets again.
        A measured one (`measured`) is what the arm did, and position control follows a moving target
        with a first-order lag of dt / POSITION_GAIN (42 ms): played as plain targets, it would come
        out lagged twice, and a strike's peak speed with it. So the command leads the path by that lag
        (velocity feed-forward), and the arm moves as recorded. `guard` as in `run`: once it trips,
        the arm is held where it is for the rest of the action (the gripper still follows it)."""
        q = np.asarray(action, dtype=float)
        lead = self.world.dt / POSITION_GAIN if measured else 0.0
        velocity = np.gradient(q[:, :-1], duration / max(len(q) - 1, 1), axis=0) if len(q) > 1 else 0.0 * q[:, :-1]
        self.run(q[:, :-1] + lead * velocity, None, duration, guard=guard, closure_path=q[:, -1])

    def move_to(self, pos, quat, duration: float, n_way: int = 20, closure_to: float | None = None, guard=None, smooth: bool = True) -> float:
        """Straight-line TCP motion; returns the IK position error at the goal (m)."""
        path = self.plan_line(pos, quat, n_way, smooth=smooth)
        err = float(np.linalg.norm(self.ik.fk(path[-1])[0] - np.asarray(pos)))
        self.run(path, closure_to, duration, guard=guard)
        return err

    def grip(self, closure: float, duration: float) -> None:
        self.run(None, closure, duration)

    def wait(self, duration: float) -> None:
        self.run(None, None, duration)

    def close(self) -> None:
        if self._owns_ik:
            self.ik.close()


class AgentFactory:
    """Loads agents into one World for successive rollouts, reusing each model's IK client."""

    def __init__(self, world: World) -> None:
        self.world = world
        self._ik: dict[str, IKSolver] = {}
        self.loaded: list[Agent] = []

    def load(self, spec: AgentSpec) -> Agent:
        urdf = str(chain_urdf(spec.composition, spec.tcp_link))
        if urdf not in self._ik:
            p = self.world.p
            self._ik[urdf] = IKSolver(spec, spec.base_xyz, p.getQuaternionFromEuler([0, 0, spec.base_yaw]))
        agent = Agent(self.world, spec, ik=self._ik[urdf])
        self.loaded.append(agent)
        return agent

    def release(self) -> None:
        """Forget the agents of the finished rollout (their bodies go with the next world reset)."""
        self.loaded.clear()
