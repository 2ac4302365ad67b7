# The paper's reference experiment (Konoplin et al., Fig. 5) and the default of
# `uuv-drake run`: the vehicle hovers over a 200 L barrel on the seabed in a 0.1 m/s
# current with 100 ms navigation delay; the stereo camera scans it, the identifier
# finds and verifies it (eq. 1-2), the two cleaning paths are carried onto it (eq. 3),
# projected onto the scanned surface (the real barrel has a dent and a fouling patch
# the model lacks) and smoothed; the arm reaches the set force, cleans the
# longitudinal path (60 / 90 / 60 N) and the transverse arc (60 / 90 N) at 2 cm/s, and
# retracts. No force sensor: the force comes from the joint torques.
# How these values were chosen: docs/tuning.md.
description: Identify a dented, fouled barrel and clean two paths on it with 60/90/60 N and 60/90 N at 2 cm/s.
seed: 4
duration_s: 150.0
stages: [stabiliser, camera, identifier, arm_control]
plant:
  seabed_z_W_m: -1.522
arm:
  # Stowed to starboard, out of the camera's view while it scans.
  initial_q_rad: [1.57, -0.5, 0.0, 0.0, 0.5, 0.0]
  # Cranked 0.4 rad: keeps the wrist off its q5 = 0 singularity over the top line.
  tool_model: tool_cranked.sdf
objects:
  - kind: barrel
    name: barrel
    position_W_m: [0.85, 0.0, -1.22]
    rpy_W_rad: [0.0, 0.0, 3.141592653589793]
    dents:
      - {center_axial_m: 0.07, center_angle_rad: 0.0, depth_m: 0.008, radius_m: 0.07}
    fouling:
      - {thickness_m: 0.006, center_axial_m: 0.0, center_angle_rad: 0.5,
         extent_axial_m: 0.12, extent_angle_rad: 0.6}
current:
  velocity_W_mps: [0.1, 0.0, 0.0]
navigation:
  delay_s: 0.1
  position_noise_m: 0.0005
  attitude_noise_rad: 0.0005
# The vehicle's INS (IMU between the delayed 10 Hz samples) for the stabiliser and
# the double correction along the tool axis; the raw samples across it.
navigation_filter:
  enabled: true
force_estimator:
  vehicle_acceleration_source: imu
stabiliser:
  # On the INS's velocity: what the stabiliser's model of the hull gets wrong (thruster
  # gains, the current, the fed-forward arm wrench) estimated from the hull's momentum.
  disturbance_observer_bandwidth_radps: [2.0, 2.0, 2.0, 2.0, 2.0, 2.0]
# What the controllers believe, as a real vehicle knows itself (docs/controller_model.md):
# masses weighed, volumes from CAD, hydrodynamic coefficients from a towing tank or
# strip theory, friction from a bench test, thrust curves from a bollard test.
controller_model:
  link_mass: 0.02
  link_center_of_mass: 0.02
  buoyancy_volume: 0.01
  added_mass: 0.10
  linear_drag: 0.10
  quadratic_drag: 0.10
  joint_viscous_friction: 0.20
  joint_coulomb_friction: 0.20
  rotor_inertia: 0.05
  vehicle_mass: 0.02
  vehicle_inertia: 0.05
  thruster_gain: 0.05
camera:
  rate_hz: 2.0
  stop_after_s: 0.0
identification:
  object_name: barrel
  identify_at_s: 0.0
paths:
  # Scan points moved onto a local quadric fit and the tool sphere dropped onto the
  # scan: the stereo noise stays out of the commanded path.
  - name: longitudinal
    kind: barrel_longitudinal
    segment_forces_N: [60.0, 90.0, 60.0]
    force_ramp_s: 0.1
    # The tip sphere (r 25 mm) stays clear of the hoops' flanks.
    line_length_m: 0.30
    surface_fit_radius_m: 0.02
    normal_smoothing_radius_m: 0.02
    smoothing_rms_m: 5.0e-4
    smoothing_max_error_m: 2.0e-3
    tool_envelope: scan
  - name: transverse
    kind: barrel_transverse
    segment_forces_N: [60.0, 90.0]
    axial_position_m: 0.0
    # ±46° over the top, from the station. Wider arcs (the tool roll planned along them,
    # the vehicle lowered for them: paths.1.station_offset_W_m) reach ±83° but push the
    # thrusters to their limits at the far flank (docs/tuning.md, paths.arc_span_rad).
    arc_span_rad: 1.6
    surface_fit_radius_m: 0.02
    # Normals over 10 mm: the tool axis follows the fouling patch's 6 mm edges.
    normal_smoothing_radius_m: 0.01
    smoothing_rms_m: 5.0e-4
    smoothing_max_error_m: 2.0e-3
    tool_envelope: scan
output:
  transient_s: 0.0
  # 20 replay frames a second: recording.html of the 150 s run stays under 10 MB.
  publish_period_s: 0.05
