# /cab/joint_states [sensor_msgs/msg/JointState] at t = 5 s of cab_seat / bumps_both_sides_4p4kmh
# ros2 topic pub /cab/joint_states sensor_msgs/msg/JointState "$(cat cab__joint_states.yaml)"
header:
  stamp: {sec: 5, nanosec: 0}
  frame_id: ''
name: [cab_z, cab_roll, cab_pitch, seat_z]
position: [0.0725933521038706, 2.558248080175819e-16, 0.04282391592690521, 0.08139841320298102]
velocity: [-0.009062472196060378, 1.1433056605516707e-14, -0.002648481459971222, -0.014538245898549053]
effort: []
