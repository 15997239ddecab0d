<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vib_twin</name>
  <version>0.1.0</version>
  <description>Digital-twin nodes for vibration engineering: tractor cab and seat suspension,
    pneumatic isolation table with XY stage, high-pressure pipe-joint durability rig.</description>
  <maintainer email="vib_twin@example.com">vib_twin developers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every runtime dependency, by its rosdep key. ROS packages: -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <!-- Python packages with a rosdep key (python3-rosbags-pip installs rosbags with pip): -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- No rosdep key exists for mcap, pyarrow, dask, distributed or backports.zstd (Python
       before 3.14): the README's "On a ROS 2 machine" installs them with pip. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
