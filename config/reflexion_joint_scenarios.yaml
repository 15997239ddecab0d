# Scenarios of the pipe-joint twin (seed 002, sections 4-5). SI units.
# kind: free | forced (the unconstrained 7-DOF joint, offline) | yaw_test (the rig, §5)
# initial: neutral (x_G = d, all else zero) | equilibrium (the static equilibrium at rest)
# force_at_e: [F_X, F_Y, F_Z, M_X, M_Y, M_Z] amplitudes (N, N m) of a sine at force_frequency
free_response:
  description: "x_G(0) = d, all else zero, pressures on (Fig. 7): 975 Hz ball X ringing,
    X -> 0.24 mm, a slow ~3.8 Hz vertical/pitch mode"
  kind: free
  initial: neutral
  duration: 0.5
forced_fx:
  description: "F_X = 1e4 sin(2 pi t) N at E (Fig. 8): slider contact pulses at the stroke ends"
  kind: forced
  initial: equilibrium
  force_at_e: [1.0e+4, 0.0, 0.0, 0.0, 0.0, 0.0]
  force_frequency: 1.0           # Hz
  duration: 2.0
forced_fz:
  description: "F_Z = 1e3 sin(2 pi t) N at E (Fig. 9): coupled Z, yaw, X and vertical/pitch"
  kind: forced
  initial: equilibrium
  force_at_e: [0.0, 0.0, 1.0e+3, 0.0, 0.0, 0.0]
  force_frequency: 1.0           # Hz
  duration: 2.0
yaw_test:
  description: "the durability rig (section 5): phi_d = (pi/18) sin(pi t), PD on E's X and Z
    (eq. 7), Y = Z = theta = psi = 0 held (eq. 6); two periods"
  kind: yaw_test
  initial: equilibrium
  duration: 4.0
