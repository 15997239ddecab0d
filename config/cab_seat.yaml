# cab_seat_sim parameters: ROS 2 params-file format, SI units (m, rad, s, N, kg).
# Values from seed 000 (Choy, Kim & Kim), Table 1 and the mount positions of section 3,
# converted from the paper's mm once, here. Positions are in the paper's body frame
# (origin: engine/transmission-housing boundary on the transmission input shaft;
# x forward, y left, z up = REP-103 base_link axes).
#
#   ros2 run vib_twin cab_seat_sim --ros-args --params-file config/cab_seat.yaml \
#       -p scenario:=bumps_one_side_4p4kmh
cab_seat_sim:
  ros__parameters:
    scenario: bumps_both_sides_4p4kmh   # a key of cab_seat_scenarios.yaml
    scenarios_file: ""                  # "" = the packaged config/cab_seat_scenarios.yaml
    excitation_file: ""                 # CSV t,q1..q4 (m) or t,a1..a4 (m/s^2); overrides scenario
    drift_removal: zero_phase           # acceleration files: zero_phase | causal (= the live route)
    excitation_highpass: 0.2            # Hz, cut-off of the drift removal of measured accelerations
    base_excitation: scenario           # scenario (or excitation_file) | mount_imu (live streams)
    mount_imu_topics: [/cab/mount_1/imu, /cab/mount_2/imu, /cab/mount_3/imu, /cab/mount_4/imu]
    idle_timeout: 2.0                   # s; mount_imu: the run ends when the streams stop this long
    duration: 0.0                       # s; 0 = the scenario's own length
    rate_hz: 1000.0                     # simulation and publishing rate
    real_time_factor: 1.0               # 1 = wall-clock pace, 0 = as fast as possible
    wait_for_subscribers: 0             # start when every data topic has this many subscribers
    wait_timeout: 10.0                  # s to wait for them before giving up
    cab_frame: cab_link
    seat_frame: seat_link

    # Table 1: inertia properties
    cab_mass: 325.5                     # kg
    cab_roll_inertia: 171.7             # kg m^2 (I_phi_c)
    cab_pitch_inertia: 174.5            # kg m^2 (Table 1's I_psi_c is the pitch inertia)
    cab_cg_x: -0.968                    # m (-968 mm)
    cab_cg_y: 0.0
    seat_mass: 18.0                     # kg (seat alone; Table 2's 2.18 Hz implies ~69 kg seated)
    operator_mass: 0.0                  # kg carried by the seat suspension besides the seat
    seat_x: -1.178                      # m (-1178 mm)
    seat_y: 0.0
    # Table 1: suspension properties (the paper's mounts are all equal)
    seat_stiffness: 12900.0             # N/m (12.9 kN/m)
    seat_damping: 677.0                 # N s/m
    # mounts 1 front-left, 2 front-right, 3 rear-left, 4 rear-right (section 3)
    mount_x: [-0.250, -0.250, -1.288, -1.288]   # m
    mount_y: [0.348, -0.348, 0.396, -0.396]     # m
    mount_stiffness: [3693500.0, 3693500.0, 3693500.0, 3693500.0]  # N/m (3,693.5 kN/m)
    mount_damping: [1558.7, 1558.7, 1558.7, 1558.7]                # N s/m

    # IMU covariances (REP-145): those of the accelerometer/gyro the twin stands in for, so
    # fusion downstream treats the twin like the real sensor: 0.01 m/s^2, 0.001 rad/s,
    # 0.001 rad standard deviations. The values are noise-free unless noise_seed >= 0.
    imu:
      linear_acceleration_variance: 1.0e-4
      angular_velocity_variance: 1.0e-6
      orientation_variance: 1.0e-6
    noise_seed: -1                      # >= 0: white noise of these variances, from this seed

    # Tractor body on tyres, between road and mounts. The paper gives none of these
    # (it measured the mount motion); they are typical of a 47 hp 4WD tractor:
    tractor:
      wheelbase: 2.0              # m; 47 hp 4WD tractors: 1.9-2.1 m
      front_axle_x: 0.75          # m; front axle under the engine, ahead of the origin
                                  #    (rear axle then at -1.25 m, under the rear mounts)
      front_track: 1.25           # m
      rear_track: 1.30            # m
      body_mass: 1800.0           # kg; ~2,100 kg operating mass less the 325.5 kg cab
      body_roll_inertia: 550.0    # kg m^2; radius of gyration ~0.55 m
      body_pitch_inertia: 1800.0  # kg m^2; radius of gyration ~1.0 m
      body_cg_x: -0.45            # m; 40 % front / 60 % rear static load split
      front_tyre_stiffness: 180000.0  # N/m per tyre (7.50-16 class at ~2 bar)
      front_tyre_damping: 1500.0      # N s/m per tyre (tyre damping ratio 5-8 %)
      rear_tyre_stiffness: 300000.0   # N/m per tyre (13.6-28 class at ~1.2 bar)
      rear_tyre_damping: 2500.0       # N s/m per tyre
      # resulting body modes ~3.5-4.3 Hz, the 2-4 Hz bounce/pitch range reported for tractors
