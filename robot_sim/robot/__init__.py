"""The simulated robot: diff-drive base, D435i, LiDAR, IMU, encoders, odometry and the sensor Rig."""
