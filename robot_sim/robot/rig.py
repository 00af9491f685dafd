"""The sensor rig: one simulated clock driving physics, wheels, D435i, LiDAR, gyro and odometry.

Everything downstream talks to the robot through `Rig`. Estimated poses come from the odometry
(`estimated_pose`, `T_world_cam_est`); the simulator's truth (`true_pose`, `T_world_cam_true`,
segmentation) exists for scoring only. The odom frame is anchored at the spawn pose, which the
robot is given at start-up (T_world_odom), so T_world_base_est = T_world_odom @ T_odom_base.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np
import pybullet as p

from robot_sim.errors import SimError
from robot_sim.robot import frames
from robot_sim.robot.base import DiffDriveBase, DiffDriveConfig, VelocityCommandReport
from robot_sim.robot.camera import CameraFrame, D435iCamera, D435iConfig
from robot_sim.robot.lidar import Lidar2D, LidarConfig, Scan, put_robot_in_own_group
from robot_sim.robot.odometry import LidarOdometry, LidarOdometryConfig, OdometryStats, WheelModel, WheelOdometry
from robot_sim.robot.proprio import EncoderConfig, GyroConfig, Gyro, WheelEncoders

_EPS = 1e-9
# Pose jump (m, quaternion units) between two Rig.step calls that counts as a teleport; resting
# objects jitter by ~1e-6 and must not be woken by that.
TELEPORT_THRESHOLD = 1e-3


@dataclass(frozen=True)
class RigConfig:
    seed: int = 0
    physics_hz: float = 240.0
    odometry_rate_hz: float = 60.0          # filter propagation = T_odom_base publication rate
    camera_enabled: bool = True
    collision_check_every: int = 4          # physics steps between contact checks
    # Let Bullet deactivate world objects that have come to rest (they wake on contact). Resting
    # objects otherwise cost most of the physics step. Objects the world teleports (relocation
    # events) are woken at the start of the next Rig.step, so they fall and settle normally.
    sleep_resting_objects: bool = True
    floor_contact_height: float = 0.01      # contacts below this with a vertical normal = floor
    # The robot's belief about its wheels differs from the truth by these fractions, as after a
    # factory calibration (tyre compression, contact width).
    wheel_radius_belief_error: float = 0.003
    track_width_belief_error: float = -0.005
    base: DiffDriveConfig = field(default_factory=DiffDriveConfig)
    camera: D435iConfig = field(default_factory=D435iConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    gyro: GyroConfig = field(default_factory=GyroConfig)
    encoders: EncoderConfig = field(default_factory=EncoderConfig)
    odometry: LidarOdometryConfig = field(default_factory=LidarOdometryConfig)

    def __post_init__(self):
        if not self.physics_hz > 0 or not self.odometry_rate_hz >= 10.0:
            raise SimError("RigConfig needs physics_hz > 0 and odometry_rate_hz >= 10")
        if self.collision_check_every < 1:
            raise SimError("RigConfig.collision_check_every must be >= 1")


RIG_PRESETS = {
    "default": RigConfig,
    "d435i_640x480": lambda: RigConfig(camera=D435iConfig(width=640, height=480)),
    "no_camera": lambda: RigConfig(camera_enabled=False),
}


def rig_preset(name: str, **overrides) -> RigConfig:
    if name not in RIG_PRESETS:
        raise SimError(f"unknown rig preset {name!r}; valid: {sorted(RIG_PRESETS)}")
    known = {f.name for f in fields(RigConfig)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise SimError(f"unknown RigConfig field(s) {unknown}; valid: {sorted(known)}")
    return replace(RIG_PRESETS[name](), **overrides)


@dataclass
class PoseEstimate:
    stamp: float
    T_odom_base: np.ndarray             # (4, 4)
    covariance: np.ndarray | None       # (3, 3) over x, y, yaw; None for dead reckoning

    @property
    def pose2d(self) -> tuple[float, float, float]:
        return frames.pose2d_from_se3(self.T_odom_base)


@dataclass
class RigStats:
    physics_steps: int = 0
    camera_frames: int = 0
    scans: int = 0
    commands: int = 0
    clipped_commands: int = 0
    collision_events: int = 0
    colliding_bodies: set = field(default_factory=set)


class Rig:
    """Robot + sensors + odometry inside an apartment (or any pybullet client).

    `world` is an Apartment-like object (client, static_body_ids, object_body_ids, spawn_pose,
    time_step) or a bare pybullet client id, whose bodies present now all count as static.

    step(dt) advances the clock; set_velocity(v, w) -> VelocityCommandReport; latest_camera_frame(),
    latest_scan(); estimated_pose() (T_odom_base + covariance), estimated_T_world_base(),
    wheel_odometry_pose() (dead reckoning); true_pose() (evaluation only); collision_events,
    touching_static_bodies(); stats / odometry_stats; close().
    """

    def __init__(self, world, config: RigConfig | None = None,
                 spawn_pose: tuple[float, float, float] | None = None):
        self.config = cfg = config or RigConfig()
        self._world = world
        if not isinstance(world, int) and not hasattr(world, "client"):
            raise SimError(f"Rig needs an apartment (with .client) or a pybullet client id, got {type(world).__name__}")
        if isinstance(world, int):
            self.client = world
            self.static_body_ids = frozenset(p.getBodyUniqueId(i, physicsClientId=world)
                                             for i in range(p.getNumBodies(physicsClientId=world)))
            self.object_body_ids = frozenset()
        else:
            self.client = world.client
            self.static_body_ids = frozenset(world.static_body_ids)
            self.object_body_ids = frozenset(getattr(world, "object_body_ids", ()))
            time_step = getattr(world, "time_step", None)
            if time_step is not None and abs(time_step * cfg.physics_hz - 1.0) > 1e-6:
                raise SimError(f"world time_step {time_step} does not match RigConfig.physics_hz {cfg.physics_hz}")
            if spawn_pose is None:
                spawn_pose = getattr(world, "spawn_pose", None)
        if spawn_pose is None:
            raise SimError("Rig needs a spawn_pose (x, y, yaw) when the world has none")
        spawn_pose = tuple(float(v) for v in spawn_pose)
        if len(spawn_pose) != 3 or not all(map(math.isfinite, spawn_pose)):
            raise SimError(f"spawn_pose must be three finite numbers (x, y, yaw), got {spawn_pose}")
        p.setTimeStep(1.0 / cfg.physics_hz, physicsClientId=self.client)

        streams = np.random.SeedSequence(cfg.seed).spawn(5)
        rng = [np.random.default_rng(s) for s in streams]
        self.base = DiffDriveBase(self.client, cfg.base, spawn_pose)
        put_robot_in_own_group(self.client, self.base.body_id)
        self._check_spawn(spawn_pose)

        self.T_world_odom = frames.se3_from_pose2d(*spawn_pose)
        self.T_base_cam = cfg.base.T_base_camera_optical
        self.camera = D435iCamera(self.client, cfg.camera, rng[0]) if cfg.camera_enabled else None
        self.lidar = Lidar2D(self.client, cfg.lidar, cfg.base.T_base_lidar, rng[1])
        self.gyro = Gyro(cfg.gyro, rng[2], spawn_pose[2])
        self.encoders = WheelEncoders(cfg.encoders, rng[3], self.base.wheel_angles())
        wheel_model = WheelModel(cfg.base.wheel_radius * (1 + cfg.wheel_radius_belief_error),
                                 cfg.base.track_width * (1 + cfg.track_width_belief_error))
        self.odometry = LidarOdometry(cfg.odometry, wheel_model)
        self.wheel_odometry = WheelOdometry(wheel_model)

        self.stats = RigStats()
        self._steps = 0
        self._target_time = 0.0
        self._last_propagation = 0.0
        self._next_odom = 1.0 / cfg.odometry_rate_hz
        self._next_scan = 0.0
        self._next_camera = 0.0
        self._in_contact: set[int] = set()
        self._object_poses: dict[int, np.ndarray] = {}
        self._manage_object_sleep()
        self._scan: Scan | None = None
        self._frame: CameraFrame | None = None
        self._estimate = PoseEstimate(0.0, np.eye(4), self.odometry.covariance)
        self._fire_sensors(0.0)

    # ---- time -------------------------------------------------------------------------------
    @property
    def sim_time(self) -> float:
        return self._steps / self.config.physics_hz

    def step(self, dt: float) -> None:
        """Advance the simulated clock by dt seconds (physics at physics_hz, sensors on their rates)."""
        if not (dt >= 0 and math.isfinite(dt)):
            raise SimError(f"Rig.step needs a finite dt >= 0, got {dt!r}")
        self._target_time += dt
        self._manage_object_sleep()
        h = 1.0 / self.config.physics_hz
        while self.sim_time + h / 2 <= self._target_time:
            self._physics_step(h)

    def _physics_step(self, h: float) -> None:
        self.base.apply_limits(h)
        p.stepSimulation(physicsClientId=self.client)
        self._steps += 1
        self.stats.physics_steps += 1
        if self._steps % self.config.collision_check_every == 0:
            self._update_collisions()
        self._fire_sensors(self.sim_time)

    def _fire_sensors(self, t: float) -> None:
        cfg = self.config
        odom_due = t >= self._next_odom - _EPS
        scan_due = t >= self._next_scan - _EPS
        cam_due = self.camera is not None and t >= self._next_camera - _EPS
        if not (odom_due or scan_due or cam_due):
            return
        self._propagate(t)
        if odom_due:
            self._next_odom += 1.0 / cfg.odometry_rate_hz
        if scan_due:
            self._next_scan += 1.0 / cfg.lidar.rate_hz
            self._scan = self.lidar.scan(self.base.T_world_base(), t)
            self.stats.scans += 1
            self.odometry.update_scan(self._scan.points_base())
            self._publish(t)
        if cam_due:
            self._next_camera += 1.0 / cfg.camera.rate_hz
            self._frame = self._render(t)
            self.stats.camera_frames += 1

    def _propagate(self, t: float) -> None:
        dt = t - self._last_propagation
        if dt <= _EPS:
            return
        self._last_propagation = t
        d_left, d_right = self.encoders.sample(self.base.wheel_angles())
        rate = self.gyro.sample(self.base.pose2d()[2], dt)
        self.odometry.predict(d_left, d_right, rate, dt)
        self.wheel_odometry.update(d_left, d_right)
        self._publish(t)

    def _publish(self, t: float) -> None:
        self._estimate = PoseEstimate(t, frames.se3_from_pose2d(*self.odometry.pose), self.odometry.covariance)

    def _render(self, t: float) -> CameraFrame:
        T_true = self.base.T_world_base() @ self.T_base_cam
        T_est = self.T_world_odom @ self._estimate.T_odom_base @ self.T_base_cam
        rgb, depth, seg = self.camera.render(T_true)
        rgb, depth = self.camera.apply_sensor_model(rgb, depth)
        return CameraFrame(rgb, depth, self.camera.K.copy(), t, T_est, T_true, seg)

    def _manage_object_sleep(self) -> None:
        """Enable sleeping for (new) objects and wake any object moved since the last check."""
        if not self.config.sleep_resting_objects or isinstance(self._world, int):
            return
        c = self.client
        objects = frozenset(getattr(self._world, "object_body_ids", ()))
        for body in objects:
            pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=c)
            pose = np.array(pos + orn)
            last = self._object_poses.get(body)
            if last is None:
                p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING, physicsClientId=c)
            elif np.max(np.abs(pose - last)) > TELEPORT_THRESHOLD:
                p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_WAKE_UP, physicsClientId=c)
            self._object_poses[body] = pose
        for gone in set(self._object_poses) - objects:
            del self._object_poses[gone]

    # ---- commands and sensors ---------------------------------------------------------------
    def set_velocity(self, v: float, w: float) -> VelocityCommandReport:
        """Body velocity target (m/s, rad/s); limits clip it and the report says how."""
        report = self.base.set_target(v, w)
        self.stats.commands += 1
        self.stats.clipped_commands += int(report.clipped)
        return report

    def latest_camera_frame(self) -> CameraFrame | None:
        return self._frame

    def detail_image(self, frame: CameraFrame) -> np.ndarray:
        """The latest frame's colour at D435iConfig.detail_scale x its size, rendered now from the
        frame's camera pose. On demand, because a detail render costs about four plain ones and a
        perception pipeline looks at few frames; objects moved since the frame's stamp (at most
        the last step) show where they are now."""
        if self.camera is None or self.camera.cfg.detail_scale == 1:
            raise SimError("detail_image needs a camera with D435iConfig.detail_scale > 1")
        if frame is not self._frame:
            raise SimError(f"detail_image: frame at t={frame.stamp:.3f} s is not the latest camera frame "
                           f"(t={self._frame.stamp if self._frame else float('nan'):.3f} s); the view has moved on")
        return self.camera.render_detail(frame.T_world_cam_true)

    def latest_scan(self) -> Scan | None:
        return self._scan

    def estimated_pose(self) -> PoseEstimate:
        """T_odom_base from LiDAR odometry with its (x, y, yaw) covariance."""
        return self._estimate

    def estimated_T_world_base(self) -> np.ndarray:
        return self.T_world_odom @ self._estimate.T_odom_base

    def wheel_odometry_pose(self) -> PoseEstimate:
        """Encoder-only dead reckoning, for comparison."""
        return PoseEstimate(self._last_propagation, frames.se3_from_pose2d(*self.wheel_odometry.pose), None)

    @property
    def odometry_stats(self) -> OdometryStats:
        return self.odometry.stats

    def true_pose(self) -> np.ndarray:
        """T_world_base from the simulator: evaluation only."""
        return self.base.T_world_base()

    # ---- contacts ---------------------------------------------------------------------------
    def _on_floor(self, contact) -> bool:
        """Wheels and casters standing on the ground: low contact point, vertical normal."""
        return contact[6][2] < self.config.floor_contact_height and abs(contact[7][2]) > 0.9

    def _static_contacts(self, bodies) -> tuple[dict[int, tuple], set[int]]:
        """Non-floor contacts with `bodies`: (touching body -> first contact point, bodies near).

        Near = within Bullet's contact margin; a collision event ends only once the robot has
        left that margin, so a robot grinding along a wall is one event, not many."""
        touching, near = {}, set()
        for c in p.getContactPoints(bodyA=self.base.body_id, physicsClientId=self.client):
            other = c[2]
            if other not in bodies:
                continue
            if self._on_floor(c):
                continue
            near.add(other)
            if c[8] <= 0.0 and other not in touching:
                touching[other] = c
        return touching, near

    def _update_collisions(self) -> None:
        touching, near = self._static_contacts(self.static_body_ids)
        new = set(touching) - self._in_contact
        self.stats.collision_events += len(new)
        self.stats.colliding_bodies |= new
        self._in_contact = set(touching) | (self._in_contact & near)

    def touching_static_bodies(self) -> set[int]:
        """Static bodies (walls, furniture; not the floor) the robot touches right now."""
        return set(self._static_contacts(self.static_body_ids)[0])

    @property
    def collision_events(self) -> int:
        """Times the robot started touching a static body (floor excluded)."""
        return self.stats.collision_events

    def _check_spawn(self, pose) -> None:
        bodies = self.static_body_ids | self.object_body_ids
        for other in sorted(bodies):
            for c in p.getClosestPoints(self.base.body_id, other, 0.0, physicsClientId=self.client):
                if not self._on_floor(c):
                    name = p.getBodyInfo(other, physicsClientId=self.client)[1].decode()
                    p.removeBody(self.base.body_id, physicsClientId=self.client)
                    raise SimError(f"robot spawn pose (x={pose[0]:.3f}, y={pose[1]:.3f}, yaw={pose[2]:.3f}) "
                                   f"intersects body {other} ({name})")

    def close(self) -> None:
        p.removeBody(self.base.body_id, physicsClientId=self.client)
