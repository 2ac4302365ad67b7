# The vehicle hovering with the arm held still in a current. The thrusters hold
# a constant trim (the wrench that cancels the net weight/buoyancy at the start
# pose); the closed-loop stabiliser is the `stabiliser` stage.
description: Vehicle + arm hovering in a 0.2 m/s current, thrusters at constant trim.
seed: 1
duration_s: 30.0
stages: []
current:
  velocity_W_mps: [0.2, 0.0, 0.0]
objects: []
