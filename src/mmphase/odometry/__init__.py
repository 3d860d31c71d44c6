"""Odometry: per-frame velocity (and yaw rate or gyro) integrated to a trajectory."""
