"""totp_ros: time-optimal retiming of robot joint paths for ROS 2 (phase-plane solver, Pinocchio dynamics)."""
