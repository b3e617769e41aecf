"""A ROS_DOMAIN_ID of one's own on this machine: for the test runs and `make demo`.

ROS 2 on Linux: domain IDs 0..101 are safe with the default port mapping; 0 is everyone's
default, so these use 1..101. No ROS import.
"""
from __future__ import annotations

import os
import socket

DOMAIN_MIN, DOMAIN_MAX = 1, 101


def reserve_domain_id() -> tuple[int, socket.socket]:
    """Pick a domain ID from the pid and hold it as long as the returned socket is open.

    The hold is a Linux abstract unix socket (no file anywhere, released by the kernel when
    this process ends, even on a crash): a second run that starts while this one is alive
    finds the name taken and moves on to the next ID.
    """
    span = DOMAIN_MAX - DOMAIN_MIN + 1
    start = os.getpid() % span
    for k in range(span):
        domain_id = DOMAIN_MIN + (start + k) % span
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        try:
            sock.bind(f'\0totp_ros.test.ros_domain_id.{domain_id}')
        except OSError:
            sock.close()
            continue
        return domain_id, sock
    raise RuntimeError(f'every ROS_DOMAIN_ID in {DOMAIN_MIN}..{DOMAIN_MAX} is held by another test run')
