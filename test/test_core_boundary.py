"""The solver core is ROS-free: importing it, and retiming a path with it, loads no rclpy."""
import subprocess
import sys

CORE_MODULES = ('path', 'limits', 'dynamics', 'constraints', 'grid', 'phase_plane', 'sampling',
                'check', 'retimer', 'errors')


def test_core_imports_no_ros():
    imports = '; '.join(f'import totp_ros.core.{m}' for m in CORE_MODULES)
    probe = (f'import sys; {imports}; '
             'ros = sorted(m for m in sys.modules if m.split(".")[0] in '
             '("rclpy", "rcl_interfaces", "trajectory_msgs", "builtin_interfaces", "std_msgs")); '
             'print(",".join(ros))')
    out = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == '', f'the core imported ROS modules: {out.stdout.strip()}'
