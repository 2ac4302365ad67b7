# The plant alone: thrusters at a constant trim (the wrench that cancels the
# net weight/buoyancy at the start pose), the arm held still, in a current.
description: Vehicle + arm at constant thruster trim in a 0.2 m/s current (no stabiliser).
seed: 1
duration_s: 30.0
stages: []
current:
  velocity_W_mps: [0.2, 0.0, 0.0]
