# /clock [rosgraph_msgs/msg/Clock] at t = 5 s of reflexion_joint / yaw_test
# ros2 topic pub /clock rosgraph_msgs/msg/Clock "$(cat clock.yaml)"
clock: {sec: 5, nanosec: 0}
