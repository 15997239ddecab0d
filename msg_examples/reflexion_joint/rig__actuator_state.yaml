# /rig/actuator_state [sensor_msgs/msg/JointState] at t = 5 s of reflexion_joint / yaw_test
# ros2 topic pub /rig/actuator_state sensor_msgs/msg/JointState "$(cat rig__actuator_state.yaml)"
header:
  stamp: {sec: 5, nanosec: 0}
  frame_id: housing
name: [actuator_x, actuator_z]
position: [0.3582322032279774, 7.087776292623267e-09]
velocity: [2.6378035484287344e-07, 0.19615369218774648]
effort: []
