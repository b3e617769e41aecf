"""Where this package's executables are, found the ROS way.

colcon installs console scripts in `<prefix>/lib/totp_ros/` (setup.cfg), which `ros2 run`
finds through the ament index. `make setup` makes the venv a ROS prefix of its own (the ament
index marker in its share/, links to the scripts in its lib/totp_ros/), which counts when
AMENT_PREFIX_PATH is not set, as for the Python environment's prefix in config.resolve_resource.
PATH comes last.
"""
from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

PACKAGE = "totp_ros"


def executable(name: str) -> Path:
    """The executable `name` of this package: `<prefix>/lib/totp_ros/<name>` of the totp_ros
    prefix in the ament index (AMENT_PREFIX_PATH; without it, this Python's prefix if it is an
    indexed one), else the first `name` on PATH.

    Raises FileNotFoundError saying where it looked.
    """
    prefix = _package_prefix()
    if prefix is not None:
        candidate = Path(prefix) / "lib" / PACKAGE / name
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return candidate
    found = shutil.which(name)
    if found:
        return Path(found)
    where = f"{prefix}/lib/{PACKAGE}" if prefix else "no totp_ros prefix in the ament index"
    raise FileNotFoundError(
        f"{name} not found ({where}; not on PATH): after `make setup` activate the venv "
        "(source .venv/bin/activate), after `colcon build` source install/setup.bash")


def _package_prefix() -> str | None:
    """The install prefix of totp_ros in the ament index, or None if it is not indexed."""
    if not os.environ.get("AMENT_PREFIX_PATH"):
        marker = Path(sys.prefix) / "share" / "ament_index" / "resource_index" / "packages"
        return sys.prefix if (marker / PACKAGE).is_file() else None
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        return get_package_prefix(PACKAGE)
    except PackageNotFoundError:
        return None
