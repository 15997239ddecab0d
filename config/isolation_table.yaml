# isolation_table_sim parameters: ROS 2 params-file format, SI units.
# Seed 001 (Sun, Shin & Kim), Tables 1 and 2: a 4,400 kg, 2 x 1 x 0.3 m table on four air
# springs of 5.7e5 N/m and 5.7e3 N s/m each, the same horizontally and vertically.
# Table frame (REP-103): origin at the table's centre of gravity, x along the 2 m length,
# y along the 1 m width, z up.
#
#   ros2 run vib_twin isolation_table_sim --ros-args --params-file config/isolation_table.yaml
isolation_table_sim:
  ros__parameters:
    scenario: lcd_inspection_diagonal   # a key of isolation_table_scenarios.yaml
    scenarios_file: ""                  # "" = the packaged config/isolation_table_scenarios.yaml
    duration: 0.0                       # s; 0 = the move plus the scenario's settle_time
    rate_hz: 1000.0                     # integration and publishing rate (RK4 step 1/rate_hz)
    real_time_factor: 1.0               # 1 = wall-clock pace, 0 = as fast as possible
    wait_for_subscribers: 0             # start when every data topic has this many subscribers
    wait_timeout: 10.0                  # s to wait for them and for the stage trajectory
    table_frame: table_link

    table_mass: 4400.0                  # kg (Tables 1, 2)
    table_length: 2.0                   # m, along x
    table_width: 1.0                    # m, along y
    table_thickness: 0.3                # m
    table_inertia: [0.0, 0.0, 0.0]      # kg m^2 about x, y, z at the CG; 0 = uniform box
    # isolators under the corners of the bottom face, from the centre of gravity (m)
    isolator_x: [1.0, 1.0, -1.0, -1.0]
    isolator_y: [0.5, -0.5, 0.5, -0.5]
    isolator_z: [-0.15, -0.15, -0.15, -0.15]
    isolator_stiffness: 570000.0        # N/m per spring, horizontal and vertical (5.7e5)
    isolator_damping: 5700.0            # N s/m per spring, horizontal and vertical (5.7e3)
    preload_stiffness: true             # geometric stiffness of the isolator preload

    imu:
      linear_acceleration_variance: 1.0e-8   # (1e-4 m/s^2)^2: a seismic accelerometer
      angular_velocity_variance: 1.0e-10
      orientation_variance: 1.0e-10
    noise_seed: -1                      # >= 0: white noise of these variances, from this seed

# stage_trajectory: publishes the scenario's move; run with the same scenario as the table
stage_trajectory:
  ros__parameters:
    scenario: lcd_inspection_diagonal
    scenarios_file: ""
    rate_hz: 1000.0                     # /xy_stage/joint_states at every table sample
