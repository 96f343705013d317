<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>stewart_ros</name>
  <version>0.1.0</version>
  <description>Simulation of a Stewart platform (6-DOF parallel manipulator) with ROS 2 nodes for its kinematics and dynamics.</description>
  <maintainer email="maintainers@stewart-ros.org">Stewart ROS maintainers</maintainer>
  <license>Apache-2.0</license>
  <url type="website">https://stewart-ros.org</url>

  <!-- Keys ending in -pip that rosdistro lacks are defined in rosdep/stewart_ros.yaml. -->
  <build_depend>python3-setuptools</build_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <!-- launch/ -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ros2launch</exec_depend>
  <exec_depend>robot_state_publisher</exec_depend>
  <exec_depend>rviz2</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numba-pip</exec_depend>
  <exec_depend>python3-rerun-sdk-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- stewart-ros sweep: Dask's scheduler and workers (one release of both), and its progress bar -->
  <exec_depend>python3-dask-pip</exec_depend>
  <exec_depend>python3-distributed-pip</exec_depend>
  <exec_depend>python3-tqdm-pip</exec_depend>
  <!-- stewart_ros.envs: the Gymnasium environments -->
  <exec_depend>python3-gymnasium-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-setuptools</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-psutil</test_depend>
  <test_depend>python3-pil</test_depend>
  <test_depend>python3-mujoco-pip</test_depend>
  <test_depend>python3-mcap-pip</test_depend>
  <test_depend>python3-mcap-ros2-support-pip</test_depend>
  <test_depend>python3-yourdfpy-pip</test_depend>
  <test_depend>python3-ruff-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
