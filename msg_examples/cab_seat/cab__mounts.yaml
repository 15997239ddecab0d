# /cab/mounts [sensor_msgs/msg/JointState] at t = 5 s of cab_seat / bumps_both_sides_4p4kmh
# ros2 topic pub /cab/mounts sensor_msgs/msg/JointState "$(cat cab__mounts.yaml)"
header:
  stamp: {sec: 5, nanosec: 0}
  frame_id: ''
name: [mount_1, mount_2, mount_3, mount_4]
position: [0.04185221497521277, 0.041852214975212645, 0.08629244836555088, 0.08629244836555074]
velocity: [-0.007176532070330805, -0.007176532070355906, -0.010338102941905021, -0.010338102941933585]
effort: []
