# The paper's reference experiment (Konoplin et al., Fig. 5), the default of `uuv-drake run`:
# identify a dented, fouled barrel from a stereo scan, then clean a longitudinal path
# (60 / 90 / 60 N) and a transverse arc (60 / 90 N) at 2 cm/s, with the force taken from
# the joint torques, the vehicle trimmed (floats) for the arm. Why each value:
# docs/tuning.md.
description: Identify a dented, fouled barrel and clean two paths on it with 60/90/60 N and 60/90 N at 2 cm/s.
seed: 4
duration_s: 150.0
stages: [stabiliser, camera, identifier, arm_control]
plant:
  seabed_z_W_m: -1.522
arm:
  initial_q_rad: [1.57, -0.5, 0.0, 0.0, 0.5, 0.0]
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
navigation_filter:
  enabled: true
force_estimator:
  vehicle_acceleration_source: imu
hydrodynamics:
  vehicle_center_of_buoyancy_V_m: [0.010, 0.002, 0.0]
stabiliser:
  natural_frequency_radps: [1.4, 1.4, 0.8, 0.8, 0.8, 0.8]
  disturbance_observer_bandwidth_radps: [2.0, 2.0, 2.0, 2.0, 2.0, 2.0]
trajectory:
  release_ramp_s: 5.0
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
  - name: longitudinal
    kind: barrel_longitudinal
    segment_forces_N: [60.0, 90.0, 60.0]
    force_ramp_s: 0.1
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
    arc_span_rad: 2.0
    surface_fit_radius_m: 0.02
    normal_smoothing_radius_m: 0.01
    smoothing_rms_m: 5.0e-4
    smoothing_max_error_m: 2.0e-3
    tool_envelope: scan
output:
  transient_s: 0.0
  publish_period_s: 0.05
