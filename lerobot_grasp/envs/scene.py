"""MJCF scene builder: Franka Panda + hand, table, task objects, cameras and lights.

The robot is written by us from published parameters, not copied from a mesh model:

* Kinematics: Franka's modified (Craig) Denavit-Hartenberg table, as published in the Franka
  Control Interface documentation ("Robot and interface specifications", frames and DH
  parameters).  Each body frame below is *computed* from that table by :func:`_dh_frame`.
* Joint position, velocity and torque limits: same documentation ("limits for Panda").
* Link masses, centres of mass and inertia tensors: the identified values shipped with
  ``franka_ros`` (``franka_description``), which come from Gaz et al., "Dynamic identification of
  the Franka Emika Panda robot with retrieval of feasible parameters using penalty-based
  optimization", IEEE RA-L 4(4), 2019.
* Hand: Franka Hand datasheet (0.73 kg, flange-to-TCP 0.1034 m, stroke 0-0.04 m per finger,
  70 N continuous / 140 N peak grasp force).
* Actuators: joint servos (PD, overdamped) with gains in the range used by Franka's own
  joint-impedance examples; forces clamped to the published torque limits.  Each servo tracks an
  *integrated* setpoint (MuJoCo ``intvelocity``: the control is the setpoint's velocity, the
  setpoint is actuator activation integrated at every physics step), so the setpoint moves as a
  continuous ramp inside a control step instead of jumping once per control step: a jump makes the
  servo overshoot the velocity limit, a ramp does not (see :mod:`lerobot_grasp.envs.robot`).  Reflected rotor inertia is modelled as joint armature (0.1 kg m^2).
* Collision geometry: capsules and boxes only (as the GPU-ready MuJoCo models do), so every
  contact is a cheap primitive pair; the finger pads are separate boxes with grasping friction
  (1.5) and stiff impedance (solimp 0.99/0.999), so a closed grasp holds a 0.2 kg cube with
  millimetre slip.  Pyramidal friction cones: elliptic cones with impratio 10 (mjlab's choice)
  made our cube tunnel through the table under a squeezing grasp, and cost more per step.

Everything task-specific (which objects, their sizes and colours) is passed in as
:class:`ObjectSpec`; the builder knows nothing about rewards.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# --------------------------------------------------------------------------------------------
# Published robot parameters
# --------------------------------------------------------------------------------------------

#: Modified DH parameters (a_{i-1}, d_i, alpha_{i-1}) of joints 1..7 and the flange (joint 8).
PANDA_DH: tuple[tuple[float, float, float], ...] = (
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -math.pi / 2),
    (0.0, 0.316, math.pi / 2),
    (0.0825, 0.0, math.pi / 2),
    (-0.0825, 0.384, -math.pi / 2),
    (0.0, 0.0, math.pi / 2),
    (0.088, 0.0, math.pi / 2),
    (0.0, 0.107, 0.0),  # flange
)

JOINT_NAMES: tuple[str, ...] = tuple(f"joint{i}" for i in range(1, 8))
FINGER_JOINT_NAMES: tuple[str, str] = ("finger_joint1", "finger_joint2")

#: Joint position limits [rad] (Franka docs).
JOINT_LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
JOINT_UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
#: Joint velocity limits [rad/s] (Franka docs).
JOINT_VEL_LIMIT = np.array([2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100])
#: Joint acceleration and jerk limits [rad/s^2, rad/s^3] (Franka docs, "limits for Panda"; the
#: limits libfranka's rate limiter enforces on commanded joint trajectories).
JOINT_ACC_LIMIT = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
JOINT_JERK_LIMIT = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])
#: Joint torque limits [N m] (Franka docs).
JOINT_TORQUE_LIMIT = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
#: Finger stroke [m] per finger and speed limit [m/s] per finger (Franka Hand datasheet).
FINGER_RANGE = (0.0, 0.04)
FINGER_VEL_LIMIT = 0.1
#: Grasp force per finger [N]: the Franka Hand holds up to 70 N continuous; we command 40 N,
#: inside the range Franka's own grasp examples use.  The servo on the mean-opening tendon is
#: clamped at twice this (its force splits over the two fingers).
GRASP_FORCE = 40.0

#: Home configuration: hand above the workspace, pointing down.
HOME_QPOS = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, math.pi / 4])

#: (mass [kg], com [m], inertia (ixx iyy izz ixy ixz iyz) [kg m^2]) per link, link0..link7.
#: Source: franka_description inertials (Gaz et al. 2019).
PANDA_INERTIA: tuple[tuple[float, tuple[float, ...], tuple[float, ...]], ...] = (
    (0.629769, (-0.041018, -0.00014, 0.049974), (0.00315, 0.00388, 0.004285, 8.2904e-7, 0.00015, 8.2299e-6)),
    (4.970684, (0.003875, 0.002081, -0.04762), (0.70337, 0.70661, 0.009117, -0.000139, 0.006772, 0.019169)),
    (0.646926, (-0.003141, -0.02872, 0.003495), (0.007962, 0.02811, 0.025995, -0.003925, 0.010254, 0.000704)),
    (3.228604, (0.027518, 0.039252, -0.066502), (0.037242, 0.036155, 0.01083, -0.004761, -0.011396, -0.012805)),
    (3.587895, (-0.05317, 0.104419, 0.027454), (0.025853, 0.019552, 0.028323, 0.007796, -0.001332, 0.008641)),
    (1.225946, (-0.011953, 0.041065, -0.038437), (0.035549, 0.029474, 0.008627, -0.002117, -0.004037, 0.000229)),
    (1.666555, (0.060149, -0.014117, -0.010517), (0.001964, 0.004354, 0.005433, 0.000109, -0.001158, 0.000341)),
    (0.735522, (0.010517, -0.004252, 0.061597), (0.012516, 0.010027, 0.004815, -0.000428, -0.001196, -0.000741)),
)
HAND_MASS, HAND_COM, HAND_DIAGINERTIA = 0.73, (-0.01, 0.0, 0.03), (0.001, 0.0025, 0.0017)
FINGER_MASS = 0.015
#: Hand frame: 0.107 m flange + rotation of -45 deg about z (Franka docs); TCP 0.1034 m further.
HAND_YAW = -math.pi / 4
TCP_OFFSET = 0.1034
FINGER_BASE_Z = 0.0584

#: Joint-servo gains (kp [N m/rad], kv [N m s/rad]) per arm joint, kv / kp = 0.1 s on every joint
#: (overdamped: the servo lags a ramp by 0.1 s x its speed and never overshoots it).  Chosen so
#: that tracking a setpoint within the velocity and acceleration limits does not saturate the
#: torque limits (87 / 12 N m): a saturated servo with kv x dt large against the joint inertia
#: chatters between +-limit every physics step (the 2019-era gains 4500 / 2000 N m/rad did, at
#: 8x the acceleration limit on the wrist; see docs/GRASP_CUBE.md "Joint limits").
ARM_KP = np.array([1500.0, 1500.0, 1200.0, 1200.0, 400.0, 400.0, 400.0])
ARM_KV = ARM_KP * 0.1
#: Gripper servo on the finger tendon (mean finger opening): kp [N/m], kv [N s/m].
GRIPPER_KP, GRIPPER_KV = 2000.0, 100.0
#: Finger slide joints: armature models the reflected inertia of the hand's spindle drive and
#: keeps pad contacts stiff relative to the grasp force (a 0.025 kg finger alone lets the pads
#: sink into the cube and the grasp creep); damping limits free closing speed to ~0.1 m/s
#: per finger (Franka Hand: 0.05-0.1 m/s).
FINGER_ARMATURE, FINGER_DAMPING = 1.0, 400.0

# Collision filtering: robot geoms (type 2) collide with the world and objects (type 1),
# never with each other; world and objects collide with everything.
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 2, 1
WORLD_CONTYPE, WORLD_CONAFFINITY = 1, 3
#: The floor (0.75 m under the table top) catches objects knocked off the table and nothing else
#: (no pair with the robot or the table: 4 & 1|3 = 0 and 1 & 1 only from the objects' side).
FLOOR_CONTYPE, FLOOR_CONAFFINITY = 4, 1
FLOOR_Z = -0.75
#: Physics step of every task [s]: 4 steps per 25 Hz control step.  0.005 s costs 1.8-1.9x the env
#: step time for the same contact behaviour (docs/BENCHMARKS.md, "physics dt"; tests/test_scene.py).
PHYSICS_DT = 0.01


@dataclass(frozen=True)
class ObjectSpec:
    """A free rigid body the task places (the cube, a block, a distractor)."""

    name: str
    shape: str = "box"  # box | cylinder
    size: tuple[float, ...] = (0.025, 0.025, 0.025)  # MJCF half-sizes (box) or (radius, half-height)
    mass: float = 0.1
    rgba: tuple[float, float, float, float] = (0.85, 0.2, 0.15, 1.0)
    friction: tuple[float, float, float] = (1.0, 0.01, 0.001)
    #: Park position used when the object is not part of the episode (off the table).
    park_pos: tuple[float, float, float] = (0.0, 0.0, -1.0)
    #: Whether the fingers' contact forces against this object are measured by sensors.
    sense_contacts: bool = True


@dataclass
class SceneSpec:
    objects: list[ObjectSpec] = field(default_factory=list)
    timestep: float = PHYSICS_DT
    #: Camera images are rendered at this default size (the env may override).
    camera_names: tuple[str, str] = ("front", "wrist")


def _quat_from_axis_angle(axis: tuple[float, float, float], angle: float) -> np.ndarray:
    axis_arr = np.asarray(axis, dtype=float)
    axis_arr = axis_arr / np.linalg.norm(axis_arr)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis_arr])


def _dh_frame(a: float, d: float, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """Body pos/quat in the parent frame for a modified-DH joint (theta = 0).

    T = RotX(alpha) * TransX(a) * TransZ(d) (the joint rotates about the new z axis).
    """
    pos = np.array([a, -math.sin(alpha) * d, math.cos(alpha) * d])
    quat = _quat_from_axis_angle((1.0, 0.0, 0.0), alpha)
    return pos, quat


def _fmt(v) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.atleast_1d(v))


# Primitive collision capsules per link, in each link's own frame: (fromto, radius).
# Chosen to enclose the published link outlines (Franka "Robot and interface specifications").
_LINK_CAPSULES: dict[int, list[tuple[tuple[float, ...], float]]] = {
    0: [((0, 0, 0.03, 0, 0, 0.14), 0.07), ((-0.06, 0, 0.03, 0.0, 0, 0.03), 0.07)],
    1: [((0, 0, -0.19, 0, 0, -0.05), 0.065)],
    2: [((0, 0, -0.06, 0, 0, 0.06), 0.065), ((0, 0, 0, 0, -0.2, 0), 0.06)],
    3: [((0, 0, -0.15, 0, 0, -0.03), 0.06), ((0.0825, 0, -0.06, 0.0825, 0, 0.06), 0.06)],
    4: [((0, 0, -0.06, 0, 0, 0.06), 0.06), ((-0.0825, 0.02, 0, -0.0825, 0.25, 0), 0.06)],
    5: [((0, 0, -0.24, 0, 0, -0.1), 0.05), ((0, 0.07, -0.1, 0, 0.07, -0.02), 0.035)],
    6: [((0, 0, -0.05, 0, 0, 0.03), 0.055), ((0.0, 0, 0, 0.088, 0, 0), 0.05)],
    7: [((0, 0, -0.02, 0, 0, 0.07), 0.045)],
}
_LINK_RGBA = ("0.92 0.92 0.93 1", "0.25 0.25 0.27 1")


def _robot_xml() -> str:
    lines: list[str] = []
    ind = "  "

    def inertial(i: int) -> str:
        m, com, (ixx, iyy, izz, ixy, ixz, iyz) = PANDA_INERTIA[i]
        return (
            f'<inertial mass="{m}" pos="{_fmt(com)}" '
            f'fullinertia="{_fmt((ixx, iyy, izz, ixy, ixz, iyz))}"/>'
        )

    def capsules(i: int, depth: int) -> list[str]:
        out = []
        for k, (fromto, r) in enumerate(_LINK_CAPSULES[i]):
            out.append(
                f'{ind * depth}<geom name="link{i}_c{k}" class="robot_col" type="capsule" '
                f'fromto="{_fmt(fromto)}" size="{r}" rgba="{_LINK_RGBA[(i + k) % 2]}"/>'
            )
        return out

    lines.append(f'{ind * 2}<body name="link0" childclass="panda">')
    lines.append(f"{ind * 3}{inertial(0)}")
    lines += capsules(0, 3)
    depth = 3
    for j in range(7):
        a, d, alpha = PANDA_DH[j]
        pos, quat = _dh_frame(a, d, alpha)
        lines.append(f'{ind * depth}<body name="link{j + 1}" pos="{_fmt(pos)}" quat="{_fmt(quat)}" gravcomp="1">')
        depth += 1
        lines.append(f"{ind * depth}{inertial(j + 1)}")
        lines.append(
            f'{ind * depth}<joint name="{JOINT_NAMES[j]}" range="{JOINT_LOWER[j]} {JOINT_UPPER[j]}" '
            f'actuatorfrcrange="{-JOINT_TORQUE_LIMIT[j]} {JOINT_TORQUE_LIMIT[j]}"/>'
        )
        lines += capsules(j + 1, depth)
    # Flange (link8) and hand.
    a, d, alpha = PANDA_DH[7]
    pos, _ = _dh_frame(a, d, alpha)
    hand_quat = _quat_from_axis_angle((0, 0, 1), HAND_YAW)
    lines.append(f'{ind * depth}<body name="hand" pos="{_fmt(pos)}" quat="{_fmt(hand_quat)}" gravcomp="1">')
    depth += 1
    lines += [
        f'{ind * depth}<inertial mass="{HAND_MASS}" pos="{_fmt(HAND_COM)}" diaginertia="{_fmt(HAND_DIAGINERTIA)}"/>',
        f'{ind * depth}<geom name="hand_c0" class="robot_col" type="box" size="0.03 0.1 0.025" pos="0 0 0.03" rgba="0.92 0.92 0.93 1"/>',
        f'{ind * depth}<geom name="hand_c1" class="robot_col" type="capsule" fromto="0 0 0 0 0 0.01" size="0.04" rgba="0.25 0.25 0.27 1"/>',
        f'{ind * depth}<site name="tcp" pos="0 0 {TCP_OFFSET}" size="0.005" rgba="1 0 0 0.5" group="4"/>',
        f'{ind * depth}<camera name="wrist" pos="0.07 0 0.03" xyaxes="0 1 0 0.95 0 0.3" fovy="75"/>',
    ]
    for side, quat in (("left", "1 0 0 0"), ("right", "0 0 0 1")):
        jname = FINGER_JOINT_NAMES[0] if side == "left" else FINGER_JOINT_NAMES[1]
        lines += [
            f'{ind * depth}<body name="{side}_finger" pos="0 0 {FINGER_BASE_Z}" quat="{quat}" gravcomp="1">',
            f'{ind * (depth + 1)}<inertial mass="{FINGER_MASS}" pos="0 0.01 0.025" diaginertia="2.375e-6 2.375e-6 7.5e-7"/>',
            f'{ind * (depth + 1)}<joint name="{jname}" type="slide" axis="0 1 0" range="{FINGER_RANGE[0]} {FINGER_RANGE[1]}" armature="{FINGER_ARMATURE}" damping="{FINGER_DAMPING}"/>',
            # Finger body (behind the pad) and the pad that touches objects.
            f'{ind * (depth + 1)}<geom name="{side}_finger_c" class="robot_col" type="box" size="0.011 0.006 0.0275" pos="0 0.01 0.0275" rgba="0.25 0.25 0.27 1"/>',
            f'{ind * (depth + 1)}<geom name="{side}_pad" class="pad" type="box" size="0.0095 0.002 0.0115" pos="0 0.002 0.0435" rgba="0.1 0.1 0.1 1"/>',
            f'{ind * (depth + 1)}<site name="{side}_fingertip" pos="0 0 {0.0534}" size="0.004" rgba="0 1 0 0.5" group="4"/>',
            f"{ind * depth}</body>",
        ]
    depth -= 1
    lines.append(f"{ind * depth}</body>")  # hand
    for _ in range(7):
        depth -= 1
        lines.append(f"{ind * depth}</body>")
    lines.append(f"{ind * 2}</body>")  # link0
    return "\n".join(lines)


def _object_xml(obj: ObjectSpec) -> str:
    size = _fmt(obj.size)
    return (
        f'    <body name="{obj.name}" pos="{_fmt(obj.park_pos)}">\n'
        f'      <freejoint name="{obj.name}_joint"/>\n'
        f'      <geom name="{obj.name}" type="{obj.shape}" size="{size}" mass="{obj.mass}" '
        f'rgba="{_fmt(obj.rgba)}" friction="{_fmt(obj.friction)}" class="object"/>\n'
        f"    </body>"
    )


def _sensor_xml(objects: list[ObjectSpec]) -> str:
    lines = []
    for obj in objects:
        if not obj.sense_contacts:
            continue
        for side in ("left", "right"):
            # Net contact force of one pad against the object, in the contact frame (normal first).
            lines.append(
                f'    <contact name="{side}_pad_{obj.name}" geom1="{side}_pad" geom2="{obj.name}" '
                f'data="force" reduce="netforce" num="1"/>'
            )
    return "\n".join(lines)


def build_scene_xml(spec: SceneSpec) -> str:
    """Return the MJCF text of the whole scene."""
    gripper_ctrl = f"{FINGER_RANGE[0]} {FINGER_RANGE[1]}"
    actuators = []
    for j, name in enumerate(JOINT_NAMES):
        kp, kv = ARM_KP[j], ARM_KV[j]
        actuators.append(
            f'    <intvelocity name="act_{name}" joint="{name}" kp="{kp}" kv="{kv}" '
            f'ctrlrange="{-JOINT_VEL_LIMIT[j]} {JOINT_VEL_LIMIT[j]}" actrange="{JOINT_LOWER[j]} {JOINT_UPPER[j]}" '
            f'forcerange="{-JOINT_TORQUE_LIMIT[j]} {JOINT_TORQUE_LIMIT[j]}"/>'
        )
    # One servo drives both fingers through the mean-opening tendon; the equality couples them.
    actuators.append(
        f'    <position name="act_gripper" tendon="finger_mean" kp="{GRIPPER_KP}" kv="{GRIPPER_KV}" '
        f'ctrlrange="{gripper_ctrl}" forcerange="{-2 * GRASP_FORCE} {2 * GRASP_FORCE}"/>'
    )
    objects = "\n".join(_object_xml(o) for o in spec.objects)
    return f"""<mujoco model="lerobot_grasp_panda">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{spec.timestep}" integrator="implicitfast" cone="pyramidal"
          solver="Newton" iterations="20" ls_iterations="10">
    <flag warmstart="enable"/>
  </option>
  <size memory="2M"/>
  <visual>
    <global offwidth="640" offheight="480" azimuth="150" elevation="-25"/>
    <quality shadowsize="2048"/>
    <headlight ambient="0.3 0.3 0.3" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
  </visual>
  <default>
    <default class="panda">
      <joint type="hinge" axis="0 0 1" armature="0.1" damping="1" actuatorgravcomp="true"/>
      <default class="robot_col">
        <geom contype="{ROBOT_CONTYPE}" conaffinity="{ROBOT_CONAFFINITY}" condim="3" friction="0.8 0.005 0.0001" density="0" group="0"/>
      </default>
      <default class="pad">
        <geom contype="{ROBOT_CONTYPE}" conaffinity="{ROBOT_CONAFFINITY}" condim="3" friction="1.5 0.02 0.001"
              solref="0.01 1" solimp="0.99 0.999 0.001" density="0" priority="1"/>
      </default>
    </default>
    <default class="object">
      <geom contype="{WORLD_CONTYPE}" conaffinity="{WORLD_CONAFFINITY}" condim="3" solref="0.01 1" solimp="0.95 0.99 0.001"/>
    </default>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.55 0.45 0.35" rgb2="0.5 0.4 0.3" width="256" height="256"/>
    <material name="table" texture="grid" texrepeat="6 6" reflectance="0.05"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.6 0.7 0.8" rgb2="0.15 0.15 0.2" width="256" height="256"/>
  </asset>
  <worldbody>
    <light name="key" pos="0.6 -0.6 1.6" dir="-0.2 0.4 -1" directional="true" diffuse="0.7 0.7 0.7" castshadow="false"/>
    <light name="fill" pos="-0.5 0.8 1.2" dir="0.5 -0.5 -1" directional="true" diffuse="0.3 0.3 0.3" castshadow="false"/>
    <geom name="floor" type="plane" size="3 3 0.1" pos="0 0 {FLOOR_Z}" rgba="0.3 0.3 0.32 1"
          contype="{FLOOR_CONTYPE}" conaffinity="{FLOOR_CONAFFINITY}" condim="3"/>
    <geom name="table" type="box" size="0.7 0.75 0.02" pos="0.35 0 -0.02" material="table"
          contype="{WORLD_CONTYPE}" conaffinity="{WORLD_CONAFFINITY}" condim="3" friction="0.8 0.005 0.0001"/>
    <camera name="front" pos="1.35 0 0.55" xyaxes="0 1 0 -0.45 0 0.9" fovy="50"/>
{_robot_xml()}
{objects}
  </worldbody>
  <tendon>
    <fixed name="finger_mean">
      <joint joint="{FINGER_JOINT_NAMES[0]}" coef="0.5"/>
      <joint joint="{FINGER_JOINT_NAMES[1]}" coef="0.5"/>
    </fixed>
  </tendon>
  <equality>
    <joint joint1="{FINGER_JOINT_NAMES[0]}" joint2="{FINGER_JOINT_NAMES[1]}" solref="0.005 1" solimp="0.95 0.99 0.001"/>
  </equality>
  <actuator>
{chr(10).join(actuators)}
  </actuator>
  <sensor>
{_sensor_xml(spec.objects)}
  </sensor>
</mujoco>
"""


def build_model(spec: SceneSpec):
    """Compile the scene into an ``mujoco.MjModel``."""
    import mujoco

    return mujoco.MjModel.from_xml_string(build_scene_xml(spec))


if __name__ == "__main__":  # pragma: no cover - convenience: dump the MJCF
    import sys

    spec = SceneSpec(objects=[ObjectSpec("cube")])
    sys.stdout.write(build_scene_xml(spec))
