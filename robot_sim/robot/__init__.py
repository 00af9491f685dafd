"""The simulated robot: diff-drive base, D435i, LiDAR, IMU, encoders, odometry and the sensor Rig.

Everything the rest of the project needs goes through `Rig` (see rig.py); frame conventions are
in frames.py (REP-103/105 body frames, optical frame z forward / x right / y down).
"""
from robot_sim.robot.base import DiffDriveConfig, VelocityCommandReport
from robot_sim.robot.camera import CameraFrame, D435iConfig
from robot_sim.robot.lidar import LidarConfig, Scan
from robot_sim.robot.odometry import LidarOdometryConfig, OdometryStats, ScanMatcherConfig
from robot_sim.robot.proprio import EncoderConfig, GyroConfig
from robot_sim.robot.rig import RIG_PRESETS, PoseEstimate, Rig, RigConfig, RigStats, rig_preset

__all__ = ["CameraFrame", "D435iConfig", "DiffDriveConfig", "EncoderConfig", "GyroConfig", "LidarConfig",
           "LidarOdometryConfig", "OdometryStats", "PoseEstimate", "RIG_PRESETS", "Rig", "RigConfig", "RigStats",
           "Scan", "ScanMatcherConfig", "VelocityCommandReport", "rig_preset"]
