# /rig/actuator_wrench [geometry_msgs/msg/WrenchStamped] at t = 5 s of reflexion_joint / yaw_test
# ros2 topic pub /rig/actuator_wrench geometry_msgs/msg/WrenchStamped "$(cat rig__actuator_wrench.yaml)"
header:
  stamp: {sec: 5, nanosec: 0}
  frame_id: housing
wrench:
  force: {x: 43.14712445417327, y: 0.0, z: 0.7089535949969565}
  torque: {x: 0.0, y: 0.0, z: 0.0}
