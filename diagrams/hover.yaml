# Station keeping with the arm held still: the stabiliser holds the pose from
# delayed (100 ms), noisy, 10 Hz navigation in a 0.2 m/s current.
description: Vehicle + arm station keeping in a 0.2 m/s current (closed loop).
seed: 1
duration_s: 60.0
stages: [stabiliser]
# No tool contact: the plant steps at the stabiliser's 100 Hz (docs/architecture.md, Rates).
plant:
  multibody:
    time_step: 0.01
current:
  velocity_W_mps: [0.2, 0.0, 0.0]
output:
  transient_s: 30.0
