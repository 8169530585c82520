"""The agent registry (arm + gripper per embodiment) and the runtime that drives an agent.

An agent's action is its arm joint angles plus one gripper-closure value in [0, 1] (0 = open,
1 = commanded fully closed), so `dof = len(arm) + 1`; it is recorded twice, as commanded (joint
targets + closure command) and as measured (the joints and the closure read from the fingers).

Grippers are data: each driven finger joint has an open and a closed target, and a closure c in [0, 1]
sets every driven joint to open + c (closed - open). This one rule also drives the coupled joints that
PyBullet's URDF importer leaves free (<mimic> is ignored): the Barrett distal joints follow prox/3, the
Robotiq 2F-85's knuckles and inner fingers follow its finger_joint, Baxter's right finger mirrors the left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


from affcli.errors import ConfigError
from affcli.sim.urdf import Composition, ExtraLink, Mount


@dataclass(frozen=True)
class GripperSpec:
    drive: dict[str, tuple[float, float]]  # joint -> (open target, closed target)
    force: float  # N or Nm per driven joint: what the fingers squeeze with (the motor's limit)
    hold: dict[str, float] = field(default_factory=dict)  # joints held at a fixed value (e.g. Barrett spread)
    max_opening: float = 0.0  # m, inner distance between opposing pads when open (documentation + checks)
    pads: tuple[str, ...] = ()  # links whose contacts count as "finger pad touching"
    # worm-driven fingers (the Barrett hand) cannot be back-driven: a finger that stalls on the object
    # keeps its angle. Without this, F1+F2 (two fingers) shove the object against the lone thumb F3.
    self_locking: bool = False
    joint_force: dict[str, float] = field(default_factory=dict)  # per-joint limits replacing `force`

    def forces(self) -> list[float]:
        """The force limit of each driven joint, in `drive` order."""
        return [self.joint_force.get(n, self.force) for n in self.drive]


@dataclass(frozen=True)
class AgentSpec:
    name: str
    description: str
    composition: Composition
    arm_joints: tuple[str, ...]
    tcp_link: str  # tool centre point: between the fingers, z axis = approach direction
    gripper: GripperSpec
    base_xyz: tuple[float, float, float]
    base_yaw: float  # rad
    home: tuple[float, ...]  # arm joint angles, rad
    hold_joints: dict[str, float] = field(default_factory=dict)  # other joints (e.g. Baxter's left arm)
    effort_scale: float = 1.0  # multiplies the URDF effort limits used as position-control torque limits

    @property
    def dof(self) -> int:
        return len(self.arm_joints) + 1


_BARRETT_PROX_CLOSED = 2.2
_BARRETT = GripperSpec(
    drive={
        **{f"bh_f{i}_prox": (0.0, _BARRETT_PROX_CLOSED) for i in (1, 2, 3)},
        **{f"bh_f{i}_dist": (0.0, _BARRETT_PROX_CLOSED / 3.0) for i in (1, 2, 3)},
    },
    # Nm: the proximal joints push the finger at ~8 cm (about 10 N); the distal ones act at ~3 cm, so
    # a third of it gives them the same fingertip force. The three fingers squeeze with ~40 N at most.
    force=0.6,
    joint_force={f"bh_f{i}_dist": 0.2 for i in (1, 2, 3)},
    hold={"bh_spread_1": 0.0, "bh_spread_2": 0.0},
    self_locking=True,
    pads=("bh_f1_dist_link", "bh_f2_dist_link", "bh_f3_dist_link", "bh_f1_prox_link", "bh_f2_prox_link", "bh_f3_prox_link"),
)

_UR10_ARM = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")
_BAXTER_RIGHT = ("right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1", "right_w2")
_BAXTER_LEFT_TUCKED = {"left_s0": -0.6, "left_s1": -1.0, "left_e0": 0.0, "left_e1": 2.5, "left_w0": 0.0, "left_w1": 0.0, "left_w2": 0.0, "head_pan": 0.0}
_KUKA_ARM = tuple(f"lbr_a{i}" for i in range(1, 8))
_XARM_ARM = tuple(f"joint{i}" for i in range(1, 8))
_PANDA_ARM = tuple(f"panda_joint{i}" for i in range(1, 8))

_ROBOTIQ_CLOSED = 0.8
_ROBOTIQ = GripperSpec(
    drive={
        "finger_joint": (0.0, _ROBOTIQ_CLOSED),
        "right_outer_knuckle_joint": (0.0, _ROBOTIQ_CLOSED),
        "left_inner_knuckle_joint": (0.0, _ROBOTIQ_CLOSED),
        "right_inner_knuckle_joint": (0.0, _ROBOTIQ_CLOSED),
        "left_inner_finger_joint": (0.0, -_ROBOTIQ_CLOSED),
        "right_inner_finger_joint": (0.0, -_ROBOTIQ_CLOSED),
    },
    force=20.0,
    max_opening=0.085,
    pads=("left_inner_finger_pad", "right_inner_finger_pad", "left_inner_finger", "right_inner_finger"),
)


def _registry() -> dict[str, AgentSpec]:
    ur10_comp = Composition(
        base="erd:ur_description/urdf/ur10_robot.urdf",
        mounts=(Mount("asset:barrett_hand.urdf", "tool0"),),
    )
    return {
        "ur10": AgentSpec(
            name="ur10",
            description="UR10 arm (example-robot-data) + Barrett-style 3-finger hand (affcli asset)",
            composition=ur10_comp,
            arm_joints=_UR10_ARM,
            tcp_link="bh_tcp",
            gripper=_BARRETT,
            base_xyz=(-0.75, 0.0, 0.0),
            base_yaw=0.0,
            home=(0.0, -1.9, 1.9, -1.571, -1.571, 0.0),
        ),
        "baxter": AgentSpec(
            name="baxter",
            description="Baxter right arm (example-robot-data) with its electric parallel gripper",
            composition=Composition(base="erd:baxter_description/urdf/baxter.urdf"),
            arm_joints=_BAXTER_RIGHT,
            tcp_link="right_gripper",
            gripper=GripperSpec(
                drive={"r_gripper_l_finger_joint": (0.020833, 0.0), "r_gripper_r_finger_joint": (-0.020833, 0.0)},
                force=15.0,  # N per finger: a bounded squeeze of about 30 N
                max_opening=0.046,  # at the fingertips (the pads themselves open to 0.060 m)
                pads=("r_gripper_l_finger", "r_gripper_r_finger", "r_gripper_l_finger_tip", "r_gripper_r_finger_tip"),
            ),
            base_xyz=(-0.7, 0.25, 0.05),
            base_yaw=0.0,
            home=(1.271, -1.074, -0.734, 1.327, 0.328, 1.44, 2.912),  # TCP 0.3 m above the work area, pointing down
            hold_joints=_BAXTER_LEFT_TUCKED,
            # the real arm carries its own weight with gravity-compensation springs at the shoulder,
            # which the URDF doesn't model: without extra torque the 50 Nm shoulder sags under gravity
            effort_scale=3.0,
        ),
        "kuka": AgentSpec(
            name="kuka",
            description="KUKA LBR4+ (affcli asset from DH parameters) + Robotiq 2F-85 (airo-models)",
            composition=Composition(
                base="asset:kuka_lbr4.urdf",
                mounts=(Mount("airo:robotiq_2f_85", "lbr_flange"),),
                # TCP between the pads (0.130 m open, 0.144 m closed from the gripper base)
                extras=(ExtraLink("robotiq_tcp", "base_link", None, xyz=(0.0, 0.0, 0.137)),),
            ),
            arm_joints=_KUKA_ARM,
            tcp_link="robotiq_tcp",
            gripper=_ROBOTIQ,
            base_xyz=(-0.55, 0.0, 0.0),
            base_yaw=0.0,
            home=(-0.479, 0.585, 0.712, -1.467, -0.392, 1.235, -2.861),  # TCP 0.3 m above the work area
        ),
        "xarm7": AgentSpec(
            name="xarm7",
            description="xArm 7 (example-robot-data) + parallel gripper (affcli asset, xArm Gripper dimensions)",
            composition=Composition(base="erd:xarm_description/urdf/xarm7.urdf", mounts=(Mount("asset:xarm_gripper.urdf", "link_eef"),)),
            arm_joints=_XARM_ARM,
            tcp_link="xg_tcp",
            gripper=GripperSpec(
                drive={"xg_left": (0.043, 0.0), "xg_right": (0.043, 0.0)},
                force=30.0,
                max_opening=0.086,
                pads=("xg_left_finger", "xg_right_finger"),
            ),
            base_xyz=(-0.45, 0.0, 0.0),
            base_yaw=0.0,
            home=(0.0, -0.1, 0.0, 1.263, 0.0, 1.363, 0.0),  # TCP 0.3 m above the work area
        ),
        # the fifth agent, in no default scenario (a robot that joins a trained model: transfer
        # --new-agent; examples/new-robot/): the Franka Emika Panda with its own parallel hand
        "panda": AgentSpec(
            name="panda",
            description="Franka Emika Panda (example-robot-data) with its own parallel hand",
            composition=Composition(base="erd:panda_description/urdf/panda.urdf"),
            arm_joints=_PANDA_ARM,
            tcp_link="panda_hand_tcp",
            gripper=GripperSpec(
                drive={"panda_finger_joint1": (0.04, 0.0), "panda_finger_joint2": (0.04, 0.0)},
                force=35.0,  # N per finger: the hand's 70 N continuous grasp force
                max_opening=0.08,
                pads=("panda_leftfinger", "panda_rightfinger"),
            ),
            base_xyz=(-0.5, 0.0, 0.0),
            base_yaw=0.0,
            home=(0.0, -0.11, 0.0, -2.273, 0.0, 2.163, 0.785),  # TCP 0.3 m above the work area, pointing down
        ),
    }


AGENTS: dict[str, AgentSpec] = _registry()


def get_agent(name: str) -> AgentSpec:
    try:
        return AGENTS[name]
    except KeyError:
        raise ConfigError(f"unknown agent {name!r}; known agents: {', '.join(AGENTS)}") from None


def with_tool(spec: AgentSpec, *extras: ExtraLink) -> AgentSpec:
    """The same agent holding extra primitive links (e.g. the insertion rod)."""
    comp = spec.composition
    return AgentSpec(**{**spec.__dict__, "composition": Composition(comp.base, comp.mounts, comp.extras + extras, comp.strip_visual)})


def down_quat(p, yaw: float = 0.0) -> tuple[float, ...]:
    """Orientation whose z axis points down (-z world), rotated by `yaw` about the world z axis."""
    return p.getQuaternionFromEuler([math.pi, 0.0, yaw])
