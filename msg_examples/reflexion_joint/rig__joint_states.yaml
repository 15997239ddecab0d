# /rig/joint_states [sensor_msgs/msg/JointState] at t = 5 s of reflexion_joint / yaw_test
# ros2 topic pub /rig/joint_states sensor_msgs/msg/JointState "$(cat rig__joint_states.yaml)"
header:
  stamp: {sec: 5, nanosec: 0}
  frame_id: ''
name: [ball_x, ball_y, ball_z, slider_x, yaw, pitch, roll]
position: [0.00023220308159248282, 0.0, 0.0, 0.22100000014638493, -1.9798257792528212e-08,
  0.0, 0.0]
velocity: [2.659622923592782e-07, 0.0, 0.0, 1.7015638484844875e-09, -0.5479153410825137,
  0.0, 0.0]
effort: []
