import os
import subprocess
import sys
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup
from setuptools.command.develop import develop
from setuptools.command.install import install

package_name = 'totp_ros'
HERE = Path(__file__).resolve().parent


def compile_ahead(package_parent: str) -> None:
    """numba's kernels compiled into the cache of the package under `package_parent`
    (totp_ros/compile_ahead.py, in two processes, about 25 s), so that the installed node's
    first start compiles nothing. If it fails the install goes on, with a warning: the node
    then compiles on its first start."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [package_parent] + [p for p in [os.environ.get('PYTHONPATH')] if p]))
    run = subprocess.run(
        [sys.executable, '-m', 'totp_ros.compile_ahead', str(HERE / 'config' / 'panda.yaml')],
        cwd=package_parent, env=env, capture_output=True, text=True)
    if run.returncode == 0:
        print(run.stdout.strip())
    else:
        print(f'{package_name}: compiling the solver ahead failed; the node will compile it on '
              f'its first start (about 15 s):\n{run.stderr[-2000:]}', file=sys.stderr)


class InstallCompiled(install):
    """setup.py install (colcon build), then the solver compiled ahead where it was installed."""

    def run(self):
        super().run()
        if self.root is None:  # with a root (a wheel's staging) the files move and go stale
            compile_ahead(self.install_lib)


class DevelopCompiled(develop):
    """setup.py develop (colcon build --symlink-install), then the same in the source tree."""

    def run(self):
        super().run()
        if not self.uninstall:
            compile_ahead(str(HERE))


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(include=[package_name, package_name + '.*']),
    data_files=[
        # ament index marker: makes the package known to ament_index / `ros2 pkg`.
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    # colcon runs pytest for `colcon test` only when setup.py declares it (package.xml's
    # test_depend is for rosdep); both spellings, for old and new colcon-core
    tests_require=['pytest'],
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='totp_ros maintainers',
    maintainer_email='totp_ros@example.com',
    description='Time-optimal retiming of joint paths for ROS 2 (phase-plane solver, Pinocchio dynamics)',
    license='Apache-2.0',
    cmdclass={'install': InstallCompiled, 'develop': DevelopCompiled},
    entry_points={
        'console_scripts': [
            'totp_retimer = totp_ros.node:main',
            'totp_retime = totp_ros.cli:retime_main',
            'totp_plot = totp_ros.cli:plot_main',
        ],
    },
)
