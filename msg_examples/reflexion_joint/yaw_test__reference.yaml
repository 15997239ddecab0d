# /yaw_test/reference [sensor_msgs/msg/JointState] at t = 5 s of reflexion_joint / yaw_test
# ros2 topic pub /yaw_test/reference sensor_msgs/msg/JointState "$(cat yaw_test__reference.yaml)"
header:
  stamp: {sec: 5, nanosec: 0}
  frame_id: ''
name: [yaw, actuator_x, actuator_z]
position: [1.06870594095655e-16, 0.35823263472559996, -3.825967268624449e-17]
velocity: [-0.5483113556160755, 2.097821299602205e-17, 0.196295465310555]
effort: []
