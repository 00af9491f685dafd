"""The differential-drive base: our own URDF, wheel velocity control, velocity/acceleration limits.

The robot is driven only through wheel motor velocity targets with force limits, so wheel slip
(on acceleration, in turns, from caster drag) comes out of the physics rather than a noise model.
"""
from __future__ import annotations

import contextlib
import ctypes
import math
import os
import sys
import tempfile
from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from robot_sim.errors import SimError
from robot_sim.robot import frames

# Link names of the generated URDF; pybullet link indices are looked up by these names.
WHEEL_LINKS = ("left_wheel", "right_wheel")
CASTER_LINKS = ("front_caster", "rear_caster")


@dataclass(frozen=True)
class DiffDriveConfig:
    """Geometry, inertia, friction and motion limits of the base (true values used by physics)."""
    base_radius: float = 0.225          # ~0.45 m round base
    chassis_bottom: float = 0.045
    chassis_top: float = 0.32
    chassis_mass: float = 12.0
    wheel_radius: float = 0.06
    wheel_width: float = 0.03
    track_width: float = 0.34           # distance between wheel contact centres
    wheel_mass: float = 0.6
    wheel_lateral_friction: float = 0.9
    wheel_rolling_friction: float = 0.0005
    wheel_spinning_friction: float = 0.002
    wheel_max_torque: float = 4.0       # N m per wheel motor (force limit of VELOCITY_CONTROL)
    caster_radius: float = 0.03
    caster_offset_x: float = 0.16       # front caster at +x, rear at -x
    caster_friction: float = 0.02       # low-friction balls that slide
    caster_mass: float = 0.1
    mast_xy: tuple[float, float] = (-0.10, 0.0)
    mast_radius: float = 0.02
    mast_mass: float = 1.0
    camera_xyz: tuple[float, float, float] = (-0.07, 0.0, 1.15)  # optical centre in base_link
    camera_pitch_down_deg: float = 12.0
    lidar_xyz: tuple[float, float, float] = (0.06, 0.0, 0.36)    # scan plane origin in base_link
    lidar_radius: float = 0.04
    max_linear_velocity: float = 0.8      # m/s
    max_angular_velocity: float = 1.8     # rad/s
    max_linear_acceleration: float = 0.8  # m/s^2
    max_angular_acceleration: float = 3.0  # rad/s^2
    max_wheel_speed: float = 16.0          # rad/s, motor limit (0.96 m/s at the rim)

    def __post_init__(self):
        for name in ("base_radius", "wheel_radius", "track_width", "wheel_max_torque",
                     "max_linear_velocity", "max_angular_velocity", "max_linear_acceleration",
                     "max_angular_acceleration", "max_wheel_speed", "caster_radius"):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise SimError(f"DiffDriveConfig.{name} must be a positive finite number, got {value!r}")
        if self.track_width / 2 + self.wheel_width / 2 > self.base_radius + 0.05:
            raise SimError("DiffDriveConfig.track_width puts the wheels outside the base")

    @property
    def T_base_camera_optical(self) -> np.ndarray:
        return frames.T_base_optical(self.camera_xyz, math.radians(self.camera_pitch_down_deg))

    @property
    def T_base_lidar(self) -> np.ndarray:
        return frames.se3(np.eye(3), self.lidar_xyz)


def _inertial(mass: float, ixx: float, iyy: float, izz: float, xyz=(0, 0, 0)) -> str:
    return (f'<inertial><origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}"/><mass value="{mass}"/>'
            f'<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>')


def _cyl_inertia(m: float, r: float, h: float) -> tuple[float, float, float]:
    side = m * (3 * r * r + h * h) / 12.0
    return side, side, m * r * r / 2.0


def _fixed(name: str, parent: str, child: str, xyz, rpy=(0, 0, 0)) -> str:
    return (f'<joint name="{name}" type="fixed"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/></joint>')


def urdf_text(cfg: DiffDriveConfig) -> str:
    """The robot's URDF, generated from the config so geometry has one source of truth."""
    h = cfg.chassis_top - cfg.chassis_bottom
    zc = (cfg.chassis_bottom + cfg.chassis_top) / 2
    mast_h = cfg.camera_xyz[2] + 0.03 - cfg.chassis_top
    grey = '<material name="grey"><color rgba="0.35 0.35 0.38 1"/></material>'
    dark = '<material name="dark"><color rgba="0.08 0.08 0.08 1"/></material>'
    white = '<material name="white"><color rgba="0.9 0.9 0.9 1"/></material>'
    parts = ['<?xml version="1.0"?>', '<robot name="falh_diffdrive">']
    # base_link: on the ground under the robot centre (REP-105). Its inertial origin is the link
    # origin so that pybullet's base pose (inertial frame) IS base_link.
    parts.append(f'<link name="base_link">{_inertial(0.05, 1e-4, 1e-4, 1e-4)}</link>')
    ixx, iyy, izz = _cyl_inertia(cfg.chassis_mass, cfg.base_radius, h)
    parts.append(
        f'<link name="chassis">{_inertial(cfg.chassis_mass, ixx, iyy, izz)}'
        f'<visual><geometry><cylinder radius="{cfg.base_radius}" length="{h}"/></geometry>{grey}</visual>'
        f'<collision><geometry><cylinder radius="{cfg.base_radius}" length="{h}"/></geometry></collision>'
        '</link>')
    parts.append(_fixed("chassis_joint", "base_link", "chassis", (0, 0, zc)))
    wi = _cyl_inertia(cfg.wheel_mass, cfg.wheel_radius, cfg.wheel_width)
    for name, side in zip(WHEEL_LINKS, (1.0, -1.0)):
        parts.append(
            f'<link name="{name}">{_inertial(cfg.wheel_mass, wi[0], wi[1], wi[2])}'
            f'<visual><origin rpy="{math.pi / 2} 0 0"/><geometry><cylinder radius="{cfg.wheel_radius}" '
            f'length="{cfg.wheel_width}"/></geometry>{dark}</visual>'
            f'<collision><origin rpy="{math.pi / 2} 0 0"/><geometry><cylinder radius="{cfg.wheel_radius}" '
            f'length="{cfg.wheel_width}"/></geometry></collision></link>')
        # Axis +y (left) for both wheels: a positive joint velocity moves the contact point
        # backwards, so positive wheel speed drives the robot forward on either side.
        parts.append(
            f'<joint name="{name}_joint" type="continuous"><parent link="base_link"/><child link="{name}"/>'
            f'<origin xyz="0 {side * cfg.track_width / 2} {cfg.wheel_radius}"/><axis xyz="0 1 0"/>'
            '<dynamics damping="0.0" friction="0.0"/></joint>')
    ci = 0.4 * cfg.caster_mass * cfg.caster_radius ** 2
    for name, sx in zip(CASTER_LINKS, (1.0, -1.0)):
        parts.append(
            f'<link name="{name}">{_inertial(cfg.caster_mass, ci, ci, ci)}'
            f'<visual><geometry><sphere radius="{cfg.caster_radius}"/></geometry>{dark}</visual>'
            f'<collision><geometry><sphere radius="{cfg.caster_radius}"/></geometry></collision></link>')
        parts.append(_fixed(f"{name}_joint", "base_link", name,
                            (sx * cfg.caster_offset_x, 0, cfg.caster_radius)))
    mi = _cyl_inertia(cfg.mast_mass, cfg.mast_radius, mast_h)
    parts.append(
        f'<link name="mast">{_inertial(cfg.mast_mass, mi[0], mi[1], mi[2])}'
        f'<visual><geometry><cylinder radius="{cfg.mast_radius}" length="{mast_h}"/></geometry>{white}</visual>'
        f'<collision><geometry><cylinder radius="{cfg.mast_radius}" length="{mast_h}"/></geometry></collision>'
        '</link>')
    parts.append(_fixed("mast_joint", "base_link", "mast",
                        (cfg.mast_xy[0], cfg.mast_xy[1], cfg.chassis_top + mast_h / 2)))
    cx, cy, cz = cfg.camera_xyz
    parts.append(
        f'<link name="camera_link">{_inertial(0.3, 1e-3, 1e-3, 1e-3)}'
        f'<visual><origin xyz="-0.0125 0 0"/><geometry><box size="0.025 0.09 0.025"/></geometry>{grey}</visual>'
        '</link>')
    parts.append(_fixed("camera_joint", "base_link", "camera_link", (cx, cy, cz),
                        (0, math.radians(cfg.camera_pitch_down_deg), 0)))
    lx, ly, lz = cfg.lidar_xyz
    parts.append(
        f'<link name="lidar_link">{_inertial(0.2, 1e-4, 1e-4, 1e-4)}'
        f'<visual><geometry><cylinder radius="{cfg.lidar_radius}" length="0.05"/></geometry>{dark}</visual>'
        '</link>')
    parts.append(_fixed("lidar_joint", "base_link", "lidar_link", (lx, ly, lz)))
    parts.append('</robot>')
    return "\n".join(parts)


@dataclass
class VelocityCommandReport:
    """What happened to one (v, w) request: the limits never clip silently.

    `applied` is the clipped target; the acceleration limits then ramp the motors towards it,
    taking `ramp_time_s` from the velocity commanded when the request arrived."""
    requested: tuple[float, float]
    applied: tuple[float, float]
    clipped: bool
    reasons: tuple[str, ...] = field(default=())
    ramp_time_s: float = 0.0


def clip_velocity(cfg: DiffDriveConfig, v: float, w: float) -> VelocityCommandReport:
    """Clip a body-velocity request to the speed limits and the wheel motors' reach."""
    if not (math.isfinite(v) and math.isfinite(w)):
        raise SimError(f"velocity command must be finite, got v={v!r}, w={w!r}")
    reasons = []
    v_c, w_c = v, w
    if abs(v_c) > cfg.max_linear_velocity:
        v_c = math.copysign(cfg.max_linear_velocity, v_c)
        reasons.append(f"|v|={abs(v):.3f} > max_linear_velocity={cfg.max_linear_velocity}")
    if abs(w_c) > cfg.max_angular_velocity:
        w_c = math.copysign(cfg.max_angular_velocity, w_c)
        reasons.append(f"|w|={abs(w):.3f} > max_angular_velocity={cfg.max_angular_velocity}")
    rim = cfg.max_wheel_speed * cfg.wheel_radius
    fastest = abs(v_c) + abs(w_c) * cfg.track_width / 2
    if fastest > rim:
        # Scale both to keep the curvature of the requested arc.
        scale = rim / fastest
        v_c, w_c = v_c * scale, w_c * scale
        reasons.append(f"wheel speed {fastest / cfg.wheel_radius:.2f} rad/s > max_wheel_speed={cfg.max_wheel_speed}")
    return VelocityCommandReport((v, w), (v_c, w_c), bool(reasons), tuple(reasons))


@contextlib.contextmanager
def _c_stdout_silenced():
    """Point fd 1 at /dev/null for C-level prints; Python's own stdout is flushed first."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        ctypes.CDLL(None).fflush(None)   # C stdio buffers still hold the text: drop it too
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


class DiffDriveBase:
    """One robot body in a pybullet client, commanded by body velocities through wheel motors."""

    def __init__(self, client: int, cfg: DiffDriveConfig, pose_xy_yaw: tuple[float, float, float]):
        self.client = client
        self.cfg = cfg
        fd, path = tempfile.mkstemp(suffix=".urdf", prefix="falh_robot_")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(urdf_text(cfg))
            x, y, yaw = pose_xy_yaw
            # Fixed links (chassis, casters, mast, sensor heads) merge into one rigid base: same
            # dynamics, far cheaper to step than a 9-link multibody.
            with _c_stdout_silenced():     # the merge logs every link to C stdout
                self.body_id = p.loadURDF(path, [x, y, 0.0005], p.getQuaternionFromEuler([0, 0, yaw]),
                                          flags=p.URDF_MERGE_FIXED_LINKS, physicsClientId=client)
        finally:
            os.remove(path)
        self.link_index = {p.getJointInfo(self.body_id, j, physicsClientId=client)[12].decode(): j
                           for j in range(p.getNumJoints(self.body_id, physicsClientId=client))}
        if set(self.link_index) != set(WHEEL_LINKS):
            raise SimError(f"robot URDF should keep only the wheels as links, got {sorted(self.link_index)}")
        self.wheel_joints = [self.link_index[n] for n in WHEEL_LINKS]
        for j in self.wheel_joints:
            p.changeDynamics(self.body_id, j, lateralFriction=cfg.wheel_lateral_friction,
                             rollingFriction=cfg.wheel_rolling_friction,
                             spinningFriction=cfg.wheel_spinning_friction, physicsClientId=client)
        # The merged base carries the caster balls: their low friction is the base's friction.
        p.changeDynamics(self.body_id, -1, lateralFriction=cfg.caster_friction,
                         rollingFriction=0.0, spinningFriction=0.0, physicsClientId=client)
        # pybullet reports the base's inertial (COM) frame; keep the offset to recover base_link.
        info = p.getDynamicsInfo(self.body_id, -1, physicsClientId=client)
        self._T_com_base = frames.se3_inverse(frames.se3_from_pos_quat(info[3], info[4]))
        self._target = (0.0, 0.0)   # clipped (v, w) the user asked for
        self._current = (0.0, 0.0)  # acceleration-limited ramp actually sent to the motors
        self._send_wheels(0.0, 0.0)

    def set_target(self, v: float, w: float) -> VelocityCommandReport:
        report = clip_velocity(self.cfg, v, w)
        self._target = report.applied
        report.ramp_time_s = max(abs(report.applied[0] - self._current[0]) / self.cfg.max_linear_acceleration,
                                 abs(report.applied[1] - self._current[1]) / self.cfg.max_angular_acceleration)
        return report

    def apply_limits(self, dt: float) -> None:
        """Advance the acceleration-limited ramp by dt and send wheel targets to the motors."""
        if self._current == self._target:
            return
        v, w = self._current
        tv, tw = self._target
        dv_max = self.cfg.max_linear_acceleration * dt
        dw_max = self.cfg.max_angular_acceleration * dt
        v += float(np.clip(tv - v, -dv_max, dv_max))
        w += float(np.clip(tw - w, -dw_max, dw_max))
        self._current = (v, w)
        self._send_wheels(v, w)

    @property
    def commanded_velocity(self) -> tuple[float, float]:
        return self._current

    def _send_wheels(self, v: float, w: float) -> None:
        half = self.cfg.track_width / 2
        r = self.cfg.wheel_radius
        p.setJointMotorControlArray(
            self.body_id, self.wheel_joints, p.VELOCITY_CONTROL,
            targetVelocities=[(v - w * half) / r, (v + w * half) / r],
            forces=[self.cfg.wheel_max_torque] * 2, physicsClientId=self.client)

    def wheel_angles(self) -> tuple[float, float]:
        """True wheel joint angles (left, right), radians; encoders quantise these."""
        states = p.getJointStates(self.body_id, self.wheel_joints, physicsClientId=self.client)
        return states[0][0], states[1][0]

    def T_world_base(self) -> np.ndarray:
        """True base_link pose (REP-105: on the ground under the robot centre)."""
        pos, quat = p.getBasePositionAndOrientation(self.body_id, physicsClientId=self.client)
        return frames.se3_from_pos_quat(pos, quat) @ self._T_com_base

    def pose2d(self) -> tuple[float, float, float]:
        return frames.pose2d_from_se3(self.T_world_base())

    def yaw_rate(self) -> float:
        return p.getBaseVelocity(self.body_id, physicsClientId=self.client)[1][2]
