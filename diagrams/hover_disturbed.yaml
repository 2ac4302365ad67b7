# Stage 3 of the paper's method in isolation: a known 90 N push at the arm mount
# (the reaction of the arm pressing on an object) for 20 s, then released, in a
# 0.2 m/s current. The main run feeds the wrench forward to the thrusters (with
# the lead that cancels the rotors' lag); the comparison run does not. The push acts on 30–50.5 s; the vehicle block is
# taken over t >= 30 s, push and release.
description: 90 N push at the arm mount for 20 s in a 0.2 m/s current, with and without feed-forward.
seed: 2
duration_s: 60.0
stages: [stabiliser, disturbance]
# No tool contact: the plant steps at the stabiliser's 100 Hz (docs/architecture.md, Rates).
plant:
  multibody:
    time_step: 0.01
current:
  velocity_W_mps: [0.2, 0.0, 0.0]
disturbance:
  frame_name: arm_mount
  force_V_N: [0.0, 0.0, 90.0]
  start_s: 30.0
  duration_s: 20.0
  ramp_s: 0.5
output:
  transient_s: 30.0
comparisons:
  - name: no_feedforward
    set: ["stabiliser.feedforward=false"]
