# /rig/constraint_efforts [sensor_msgs/msg/JointState] at t = 5 s of reflexion_joint / yaw_test
# ros2 topic pub /rig/constraint_efforts sensor_msgs/msg/JointState "$(cat rig__constraint_efforts.yaml)"
header:
  stamp: {sec: 5, nanosec: 0}
  frame_id: ''
name: [ball_y, ball_z, pitch, roll]
position: []
velocity: []
effort: [2860.599805, -0.04126417790842685, 410.91432591217944, 0.0]
