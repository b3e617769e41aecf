"""Where this package's executables are, found the ROS way.

colcon installs console scripts in `<prefix>/lib/totp_ros/` (setup.cfg), which `ros2 run`
finds through the ament index; `make setup` (pip) puts them in the venv's `bin/`, which is on
PATH once the venv is active (`make test` and `make demo` run with it active).
"""
from __future__ import annotations

import os
import shutil
from pathlib import Path

PACKAGE = "totp_ros"


def executable(name: str) -> Path:
    """The executable `name` of this package: `<prefix>/lib/totp_ros/<name>` of the totp_ros
    prefix in the ament index (AMENT_PREFIX_PATH), else the first `name` on PATH.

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
    where = f"{prefix}/lib/{PACKAGE}" if prefix else "no totp_ros prefix in AMENT_PREFIX_PATH"
    raise FileNotFoundError(
        f"{name} not found ({where}; not on PATH): after `make setup` activate the venv "
        "(source .venv/bin/activate), after `colcon build` source install/setup.bash")


def _package_prefix() -> str | None:
    """The install prefix of totp_ros in the ament index, or None if it is not indexed."""
    if not os.environ.get("AMENT_PREFIX_PATH"):
        return None
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        return get_package_prefix(PACKAGE)
    except PackageNotFoundError:
        return None
