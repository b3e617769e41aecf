from glob import glob

from setuptools import find_packages, setup

package_name = 'totp_ros'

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
    entry_points={
        'console_scripts': [
            'totp_retimer = totp_ros.node:main',
            'totp_retime = totp_ros.cli:retime_main',
            'totp_plot = totp_ros.cli:plot_main',
        ],
    },
)
