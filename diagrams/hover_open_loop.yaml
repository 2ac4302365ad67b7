# The plant alone: thrusters at a constant trim (the wrench that cancels the
# net weight/buoyancy at the start pose), the arm held still, in a current.
description: Vehicle + arm at constant thruster trim in a 0.2 m/s current (no stabiliser).
seed: 1
duration_s: 30.0
stages: []
# No tool contact: the plant steps at the stabiliser's 100 Hz (docs/architecture.md, Rates).
plant:
  multibody:
    time_step: 0.01
current:
  velocity_W_mps: [0.2, 0.0, 0.0]
