"""The ROS-free solver core: path, limits, dynamics, constraint rows, grid, phase-plane
integration, sampling and the independent feasibility check. Nothing here imports rclpy;
the node, client, CLI and plots in the package above are adapters around it."""
