"""A stand-in RetimeTrajectory server for the ROS graph tests (not the real node).

Usage: python fake_retime_server.py NODE_NAME
Serves ~/retime (totp_ros_interfaces/srv/RetimeTrajectory) as /NODE_NAME/retime and answers
every request with success, duration = number of path points, and a message naming the
ROS_DOMAIN_ID it runs in. Prints "ready" once the service exists; ends cleanly on SIGINT or
SIGTERM, and on its parent's death (PR_SET_PDEATHSIG), so it cannot outlive the test run.
"""

import ctypes
import os
import signal
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from totp_ros_interfaces.srv import RetimeTrajectory

PR_SET_PDEATHSIG = 1


def main():
    name = sys.argv[1] if len(sys.argv) > 1 else 'fake_retimer'
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    if os.getppid() == 1:  # the parent is already gone
        return 0

    rclpy.init()
    node = Node(name)

    def retime(request, response):
        response.success = True
        response.duration = float(len(request.path.points))
        response.message = f'fake server, ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "")}'
        response.trajectory.joint_names = list(request.path.joint_names)
        return response

    node.create_service(RetimeTrajectory, '~/retime', retime)
    print('ready', flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
