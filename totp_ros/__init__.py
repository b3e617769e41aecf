"""totp_ros: time-optimal retiming of robot joint paths for ROS 2 (phase-plane solver, Pinocchio dynamics)."""
import os

# Pinocchio's batched RNEA runs on OpenMP threads (libgomp), which by default spin after each
# batch, waiting for the next: through a Panda retime a second core stayed busy (17.3 ms of
# CPU for 8.7 ms of wall time) and for about 11 ms after it, taken from whatever shares the
# machine (the controller, the planner, the client decoding our answer). Passive threads sleep
# until the next batch: 9.4 ms of CPU, the wall time the same within this machine's noise.
# libgomp reads the policy once, when the first import of pinocchio loads it, so it is set
# here, before any module of ours imports pinocchio; a policy the user set stays.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
