# /seat/imu [sensor_msgs/msg/Imu] at t = 5 s of cab_seat / bumps_both_sides_4p4kmh
# ros2 topic pub /seat/imu sensor_msgs/msg/Imu "$(cat seat__imu.yaml)"
header:
  stamp: {sec: 5, nanosec: 0}
  frame_id: seat_link
orientation: {x: 1.2788308300480194e-16, y: 0.02141032187062674, z: -2.7386457410738603e-18,
  w: 0.9997707727861403}
orientation_covariance: [1.0e-06, 0.0, 0.0, 0.0, 1.0e-06, 0.0, 0.0, 0.0, 1.0e-06]
angular_velocity: {x: 1.1433056605516707e-14, y: -0.002648481459971222, z: 6.775472610352629e-19}
angular_velocity_covariance: [1.0e-06, 0.0, 0.0, 0.0, 1.0e-06, 0.0, 0.0, 0.0, 1.0e-06]
linear_acceleration: {x: -0.43351900882248157, y: 2.588205930982803e-15, z: 10.117102993408382}
linear_acceleration_covariance: [0.0001, 0.0, 0.0, 0.0, 0.0001, 0.0, 0.0, 0.0, 0.0001]
