# /table/joint_states [sensor_msgs/msg/JointState] at t = 5 s of isolation_table / lcd_inspection_diagonal
# ros2 topic pub /table/joint_states sensor_msgs/msg/JointState "$(cat table__joint_states.yaml)"
header:
  stamp: {sec: 5, nanosec: 0}
  frame_id: ''
name: [table_x, table_y, table_z, table_roll, table_pitch, table_yaw]
position: [0.00027299368770844257, 4.269095855866809e-05, 3.034527686768877e-08, -0.0002846124611827095,
  0.0018199400011935114, -3.370562263725239e-11]
velocity: [5.705544254711096e-05, 8.731960717342917e-06, 1.918481284159779e-09, -5.803214963109999e-05,
  0.00037996060873409887, 7.760076452974837e-10]
effort: []
