# The seed's Fig. 2: a starfish among other objects (two rocks, a box) on the seabed,
# camera about 1 m away (the vehicle hovers 0.3 m lower than in the barrel scenario).
# The identifier must pick the starfish out of the clusters by the model's size, register
# it modulo its 5-fold symmetry, and verify it with circular check paths (eq. 2).
description: Identify and verify a starfish among rocks and a box on the seabed, about 1 m away.
seed: 5
duration_s: 1.0
stages: [camera, identifier]
vehicle:
  initial_position_W_m: [0.0, 0.0, -0.3]
arm:
  initial_q_rad: [2.7, 0.0, 0.0, 0.0, 0.0, 0.0]
objects:
  - kind: starfish
    name: starfish
    position_W_m: [0.75, 0.0, -1.735]
    rpy_W_rad: [0.0, 0.0, 0.4]
  - kind: rock
    name: rock_1
    position_W_m: [0.3, 0.3, -1.66]
    size_m: [0.25, 0.2, 0.18]
    seed: 1
  - kind: rock
    name: rock_2
    position_W_m: [1.25, 0.25, -1.68]
    size_m: [0.18, 0.15, 0.14]
    seed: 2
  - kind: box
    name: box
    position_W_m: [1.1, -0.22, -1.6]
    rpy_W_rad: [0.0, 0.0, 0.5]
    size_m: [0.3, 0.2, 0.3]
camera:
  rate_hz: 2.0
identification:
  object_name: starfish
  identify_at_s: 0.0
output:
  recording: false
