# joint_rig_sim and yaw_controller parameters: ROS 2 params-file format, SI units.
# Seed 002 (the "reflexion" 4-DOF high-pressure pipe joint), Table 2 converted once, here:
# kg mm^2 -> kg m^2 (x 1e-6), mm -> m, bar -> Pa (x 1e5), deg -> rad, N/mm^2 -> Pa.
# Model frame {OXYZ} of the seed: X along the pipe, Y up (gravity -Y), Z = X x Y.
#
#   ros2 run vib_twin joint_rig_sim --ros-args --params-file config/reflexion_joint.yaml
#   ros2 run vib_twin yaw_controller --ros-args --params-file config/reflexion_joint.yaml
joint_rig_sim:
  ros__parameters:
    scenario: yaw_test                  # a key of reflexion_joint_scenarios.yaml
    scenarios_file: ""                  # "" = the packaged config/reflexion_joint_scenarios.yaml
    duration: 0.0                       # s; 0 = the scenario's duration
    lockstep: true                      # wait for the command of every step (false: wall clock)
    control_period: 1.0e-4              # s; the PD is unstable below ~5 kHz (yaw_test.py)
    substeps: 10                        # RK4 steps per control period (contact: h < 1.2e-5 s)
    command_timeout: 5.0                # s without the command of the current step -> stop
    joint_state_rate: 1000.0            # Hz of /rig/joint_states and /rig/constraint_efforts
    output_rate: 10000.0                # Hz of /rig/joint_states offline for free/forced runs
    real_time_factor: 1.0               # free-running mode only: 1 = wall-clock pace
    max_yaw: 0.7854                     # rad; beyond it the free-running rig stops (diverged)
    max_ball_x: 0.005                   # m; the same for the ball's X travel
    wait_for_subscribers: 0             # start when every data topic has this many subscribers
    wait_timeout: 10.0                  # s to wait for them and for the controller
    noise_seed: -1                      # >= 0: position_noise drawn from this seed
    position_noise: 0.0                 # m or rad std on /rig/joint_states positions; 0 = none

    slider_mass: 189.6                  # kg, m1
    ball_mass: 102.1                    # kg, m2
    slider_inertia_x: 4.87              # kg m^2, I_Sx (4.87e6 kg mm^2)
    slider_inertia_y: 6.42              # kg m^2, I_Sy
    ball_inertia_x: 1.47                # kg m^2, I_Bx
    ball_inertia_y: 0.678               # kg m^2, I_By
    ball_radius: 0.18                   # m, R
    slider_bore: 0.1747                 # m, d1
    slider_outer_diameter: 0.2365       # m, d2
    flange_bore: 0.2365                 # m, d3 (= d2: pressure-balanced slider, A_S = 0)
    flat_face_angle: 0.7330382858376184 # rad, theta1 = 42 deg
    seal_pitch_angle: 1.1344640137963142 # rad, theta2 = 65 deg
    seal_yaw_angle: 1.1344640137963142  # rad, phi2 = 65 deg
    loss_factor: 0.01                   # gamma of the seal material
    back_pressure_1: 1.0e+7              # Pa, P1 = 100 bar
    back_pressure_2: 2.0e+7              # Pa, P2 = 200 bar
    internal_pressure: 2.0e+7            # Pa, P3 = 200 bar
    e: 0.137                            # m, G to E
    d: 0.22                             # m, C to G at the neutral position
    stroke_min: -0.073                  # m, x_BND1
    stroke_max: 0.001                   # m, x_BND2
    contact_stiffness: 3.8e+11           # N/m, k_w
    contact_damping: 1.7e+7              # N s/m, c_w
    seal_modulus: 2.0e+11                # Pa, E (2e5 N/mm^2)
    seal_correction: 1.1                # c_e
    seal_height: 0.0022                 # m, H
    seal_thickness: 0.005               # m, T
    damping_frequency: 6126.105674500097 # rad/s, omega of c_eq = gamma k_eq / omega (975 Hz)
    gravity: 9.80665                    # m/s^2, standard gravity along -Y

# The yaw-test controller (eq. 7 on the path of eqs. 2-5). vib-twin simulate reads this
# section too, so the offline run uses the controller the live run uses.
yaw_controller:
  ros__parameters:
    yaw_amplitude: 0.17453292519943295  # rad, pi/18 (eq. 2)
    yaw_frequency: 3.141592653589793    # rad/s, pi (eq. 2): one period per 2 s
    ball_x_target: 2.326347256e-4        # m, X-bar: the model's equilibrium (paper: 0.24 mm)
    slider_target: 0.221                # m, x_Gd (eq. 4)
    arm: 0.137                          # m, e: G to E, as the rig's e
    proportional_gain: 1.0e+8            # N/m, k_P = 1e5 N/mm
    derivative_gain: 1.0e+4              # N s/m, k_D = 10 N s/mm
    force_limit: 0.0                    # N per actuator; 0 = no saturation
    reference_rate: 1000.0              # Hz of /yaw_test/reference
    idle_timeout: 5.0                   # s without a state after the start -> exit (rig gone)
