# /table/imu [sensor_msgs/msg/Imu] at t = 5 s of isolation_table / lcd_inspection_diagonal
# ros2 topic pub /table/imu sensor_msgs/msg/Imu "$(cat table__imu.yaml)"
header:
  stamp: {sec: 5, nanosec: 0}
  frame_id: table_link
orientation: {x: -0.00014230617117770474, y: 0.0009099698658024846, z: 1.2947752962369368e-07,
  w: 0.9999995758518001}
orientation_covariance: [1.0e-10, 0.0, 0.0, 0.0, 1.0e-10, 0.0, 0.0, 0.0, 1.0e-10]
angular_velocity: {x: -5.803214963109999e-05, y: 0.00037996060873409887, z: 7.760076452974837e-10}
angular_velocity_covariance: [1.0e-10, 0.0, 0.0, 0.0, 1.0e-10, 0.0, 0.0, 0.0, 1.0e-10]
linear_acceleration: {x: -0.017849046412763973, y: -0.00279079835177517, z: 9.806632943062516}
linear_acceleration_covariance: [1.0e-08, 0.0, 0.0, 0.0, 1.0e-08, 0.0, 0.0, 0.0, 1.0e-08]
