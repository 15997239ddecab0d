# /vib_twin/config [std_msgs/msg/String] at t = 0 s of reflexion_joint / yaw_test
# ros2 topic pub /vib_twin/config std_msgs/msg/String "$(cat vib_twin__config.yaml)"
{data: "controller:\n  arm: 0.137\n  ball_x_target: 0.0002326347256\n  derivative_gain:\
    \ 10000.0\n  force_limit: 0.0\n  idle_timeout: 5.0\n  proportional_gain: 100000000.0\n\
    \  reference_rate: 1000.0\n  slider_target: 0.221\n  yaw_amplitude: 0.17453292519943295\n\
    \  yaw_frequency: 3.141592653589793\nparameters:\n  back_pressure_1: 10000000.0\n\
    \  back_pressure_2: 20000000.0\n  ball_inertia_x: 1.47\n  ball_inertia_y: 0.678\n\
    \  ball_mass: 102.1\n  ball_radius: 0.18\n  command_timeout: 5.0\n  contact_damping:\
    \ 17000000.0\n  contact_stiffness: 380000000000.0\n  control_period: 0.0001\n\
    \  d: 0.22\n  damping_frequency: 6126.105674500097\n  duration: 5.01\n  e: 0.137\n\
    \  flange_bore: 0.2365\n  flat_face_angle: 0.7330382858376184\n  gravity: 9.80665\n\
    \  internal_pressure: 20000000.0\n  joint_state_rate: 1000.0\n  lockstep: true\n\
    \  loss_factor: 0.01\n  max_ball_x: 0.005\n  max_yaw: 0.7854\n  output_rate: 10000.0\n\
    \  real_time_factor: 1.0\n  scenario: yaw_test\n  scenarios_file: ''\n  seal_correction:\
    \ 1.1\n  seal_height: 0.0022\n  seal_modulus: 200000000000.0\n  seal_pitch_angle:\
    \ 1.1344640137963142\n  seal_thickness: 0.005\n  seal_yaw_angle: 1.1344640137963142\n\
    \  slider_bore: 0.1747\n  slider_inertia_x: 4.87\n  slider_inertia_y: 6.42\n \
    \ slider_mass: 189.6\n  slider_outer_diameter: 0.2365\n  stroke_max: 0.001\n \
    \ stroke_min: -0.073\n  substeps: 10\n  wait_for_subscribers: 0\n  wait_timeout:\
    \ 10.0\n  yaw_controller.arm: 0.137\n  yaw_controller.ball_x_target: 0.0002326347256\n\
    \  yaw_controller.derivative_gain: 10000.0\n  yaw_controller.force_limit: 0.0\n\
    \  yaw_controller.idle_timeout: 5.0\n  yaw_controller.proportional_gain: 100000000.0\n\
    \  yaw_controller.reference_rate: 1000.0\n  yaw_controller.slider_target: 0.221\n\
    \  yaw_controller.yaw_amplitude: 0.17453292519943295\n  yaw_controller.yaw_frequency:\
    \ 3.141592653589793\nscenario: yaw_test\nscenario_kind: yaw_test\nsystem: reflexion_joint\n\
    vib_twin_version: 0.1.0\n"}
