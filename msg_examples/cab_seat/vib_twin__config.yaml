# /vib_twin/config [std_msgs/msg/String] at t = 0 s of cab_seat / bumps_both_sides_4p4kmh
# ros2 topic pub /vib_twin/config std_msgs/msg/String "$(cat vib_twin__config.yaml)"
{data: "parameters:\n  base_excitation: scenario\n  cab_cg_x: -0.968\n  cab_cg_y:\
    \ 0.0\n  cab_frame: cab_link\n  cab_mass: 325.5\n  cab_pitch_inertia: 174.5\n\
    \  cab_roll_inertia: 171.7\n  drift_removal: zero_phase\n  duration: 5.01\n  excitation_file:\
    \ ''\n  excitation_highpass: 0.2\n  idle_timeout: 2.0\n  imu.angular_velocity_variance:\
    \ 1.0e-06\n  imu.linear_acceleration_variance: 0.0001\n  imu.orientation_variance:\
    \ 1.0e-06\n  mount_damping:\n  - 1558.7\n  - 1558.7\n  - 1558.7\n  - 1558.7\n\
    \  mount_imu_topics:\n  - /cab/mount_1/imu\n  - /cab/mount_2/imu\n  - /cab/mount_3/imu\n\
    \  - /cab/mount_4/imu\n  mount_stiffness:\n  - 3693500.0\n  - 3693500.0\n  - 3693500.0\n\
    \  - 3693500.0\n  mount_x:\n  - -0.25\n  - -0.25\n  - -1.288\n  - -1.288\n  mount_y:\n\
    \  - 0.348\n  - -0.348\n  - 0.396\n  - -0.396\n  operator_mass: 0.0\n  rate_hz:\
    \ 1000.0\n  real_time_factor: 1.0\n  scenario: bumps_both_sides_4p4kmh\n  scenarios_file:\
    \ ''\n  seat_damping: 677.0\n  seat_frame: seat_link\n  seat_mass: 18.0\n  seat_stiffness:\
    \ 12900.0\n  seat_x: -1.178\n  seat_y: 0.0\n  tractor.body_cg_x: -0.45\n  tractor.body_mass:\
    \ 1800.0\n  tractor.body_pitch_inertia: 1800.0\n  tractor.body_roll_inertia: 550.0\n\
    \  tractor.front_axle_x: 0.75\n  tractor.front_track: 1.25\n  tractor.front_tyre_damping:\
    \ 1500.0\n  tractor.front_tyre_stiffness: 180000.0\n  tractor.rear_track: 1.3\n\
    \  tractor.rear_tyre_damping: 2500.0\n  tractor.rear_tyre_stiffness: 300000.0\n\
    \  tractor.wheelbase: 2.0\n  wait_for_subscribers: 0\n  wait_timeout: 10.0\nscenario:\
    \ bumps_both_sides_4p4kmh\nsystem: cab_seat\nvib_twin_version: 0.1.0\n"}
