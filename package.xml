<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>totp_ros</name>
  <version>0.1.0</version>
  <description>
    ROS 2 node that retimes a geometric joint path time-optimally under velocity, acceleration
    and torque limits with full rigid-body dynamics (Pinocchio), using an in-house phase-plane
    solver; it returns a trajectory_msgs/JointTrajectory for ros2_control's
    joint_trajectory_controller.
  </description>
  <maintainer email="totp_ros@example.com">totp_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <depend>rclpy</depend>
  <depend>rcl_interfaces</depend>
  <depend>trajectory_msgs</depend>
  <depend>std_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>totp_ros_interfaces</depend>
  <depend>python3-numpy</depend>
  <depend>python3-scipy</depend>
  <depend>python3-yaml</depend>
  <depend>pinocchio</depend>
  <depend>python3-numba</depend>
  <!-- totp_plot and the demo -->
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <!-- the reference solver of the tests; its rosdep key installs it with pip. The tests' robot
       models (example-robot-data) have no rosdep key: see README.md, "colcon". -->
  <test_depend>python3-toppra-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
