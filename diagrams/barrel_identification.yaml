# The seed's Fig. 3: the stereo camera under the bow sees a 200 L barrel lying on the
# seabed about 1 m away; the identifier finds it from any orientation (segment, centroid
# pre-align, ICP, hidden-point removal, ICP: eq. 1) and verifies the pose by casting
# concentric check circles onto the scan and the aligned model (eq. 2, Q).
# The arm is swung aft (joint 1 at 2.7 rad) so that it is out of the camera's view.
description: Identify and verify a barrel lying on the seabed about 1 m below the camera.
seed: 3
duration_s: 1.0
stages: [camera, identifier]
arm:
  initial_q_rad: [2.7, 0.0, 0.0, 0.0, 0.0, 0.0]
objects:
  - kind: barrel
    name: barrel
    position_W_m: [0.75, 0.0, -1.45]
    rpy_W_rad: [0.0, 0.0, 0.0]
camera:
  rate_hz: 2.0
  stop_after_s: 0.0  # one scan (t = 0): the one identified and exported
  scale_error: 0.003
identification:
  object_name: barrel
  identify_at_s: 0.0
output:
  recording: false
# The two cleaning paths are planned from the identified pose and the scan and
# exported as paths/<name>.csv (world frame).
paths:
  - name: longitudinal
    kind: barrel_longitudinal
    segment_forces_N: [60.0, 90.0, 60.0]
  - name: transverse
    kind: barrel_transverse
    segment_forces_N: [60.0, 90.0]
    axial_position_m: 0.0
    arc_span_rad: 1.6  # ±46° over the top: the hanging arm keeps its wrist clear of the limits
