# The reference experiment of the seed (Konoplin et al., Fig. 5), and the default of
# `uuv-drake run`: the vehicle hovers over a 200 L barrel lying on the seabed in a
# 0.1 m/s current with 100 ms navigation delay; the stereo camera scans it, the
# identifier finds and verifies it (eq. 1-2), the two cleaning paths are carried onto
# it (eq. 3), projected onto the scanned surface (the real barrel has a dent and a
# fouling patch the model lacks) and smoothed; the arm approaches along the normal,
# reaches the set force, cleans the longitudinal path (60 / 90 / 60 N) and then the
# transverse arc (60 / 90 N) at 2 cm/s, and retracts. No force sensor: the force
# comes from the drives' load-torque observer and underwater inverse dynamics.
description: Identify a dented, fouled barrel and clean two paths on it with 60/90/60 N and 60/90 N at 2 cm/s.
seed: 4
duration_s: 150.0
stages: [stabiliser, camera, identifier, arm_control]
plant:
  seabed_z_W_m: -1.522
arm:
  # Stowed to starboard, out of the camera's view: with the arm hanging over the
  # barrel the scan missed the far half of the longitudinal path (dent included),
  # which was then left unprojected. The joint-space transit (planning/rehearsal.py)
  # takes the arm from here to each path's start.
  initial_q_rad: [1.57, -0.5, 0.0, 0.0, 0.5, 0.0]
  # The cleaning head is cranked by 0.4 rad (models/tool_cranked.sdf). With the straight
  # tool.sdf the tool axis is joint 6's axis and, hanging over the barrel's top line, the
  # forearm lines up with it: q5 crossed 0 on the longitudinal path (min |sin q5| 0.015
  # in the rehearsal; force estimate 3.4 % RMS, from-2 s force error 2.3 / 4.3 / 4.1 %,
  # path deviation 1.20 / 2.3 mm). With the crank the tool's free roll moves the wrist
  # and the rehearsal keeps |sin q5| >= 0.37 on the longitudinal path.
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
# The vehicle's own estimate of its pose (control/navigation_filter.py): an INS on the
# hull's IMU (gyro 2e-3 rad/s, accelerometer 0.02 m/s² white per 1 kHz sample) carries
# the pose between the 10 Hz navigation samples and through their 100 ms delay; each
# sample corrects it at its own time. The raw samples (delayed, 0.5 mm / 0.5 mrad noise)
# were the force loop's largest disturbance: with perfect navigation (no noise, no
# delay) the longitudinal from-2 s force error fell 1.11/0.92/1.68 -> 0.50/0.35/1.25 %
# (along the tool axis, 50 s runs). Measured, full runs (from-2 s force L 60/90/60;
# T 60/90 %, path deviation L; T mm RMS/max, vehicle at the T 90 N segment):
#   raw navigation (before)          1.15/1.09/1.89; 1.22/2.05  0.55/1.17; 0.79/1.84  0.282 deg
#   INS: stabiliser + arm's axial    0.41/0.83/1.03; 0.61/1.89  0.69/1.47; 0.47/1.42  0.261 deg
#   INS: arm's axial only            0.68/0.79/1.23; 0.92/1.88  0.54/1.13; 0.82/1.97  0.272 deg
# (with the barrel mesh before its fouling edges were resolved). With them resolved:
#   INS: stabiliser + arm's axial    0.39/0.86/1.00; 1.11/1.66  0.72/1.46; 0.65/1.82  0.271 deg
#     (as adopted: the mesh of now, the transverse normals over 10 mm)
#   raw navigation                   1.10/0.96/1.67; 1.28/2.77  0.65/1.23; 1.02/2.37  0.478 deg
#     (the first refined mesh, 7fbcb74, the transverse normals over 20 mm)
# Fed to the arm's whole double
# correction (feed_arm_controller) it cost the path: the INS's slow error (a few tenths
# of a mm, seconds long) loads the tool sideways while static friction holds it during
# the press, and it slips 3.4 mm at the start of the path; along the tool axis only
# (feed_arm_controller_axial) the force gets the gain and the path does not pay.
navigation_filter:
  enabled: true
  imu: true
  feed_arm_controller: false
  feed_arm_controller_axial: true
  feed_stabiliser: true
force_estimator:
  # The IMU's accelerometer gives the inverse dynamics the arm base's acceleration
  # (the angular one is not measured): estimate error L 1.88 -> 1.67 % (50 s runs).
  vehicle_acceleration_source: imu
force_pid:
  # Tuned (see the tuning log): a stronger integral halves the steady error while the
  # force loop tracks the surface's ramps (error ~ ramp rate / ki); a smaller kp keeps
  # less estimate noise in k. ki 4e-3 limit-cycles (0.3 Hz) against the estimate's lag.
  # With the observer at 50 rad/s, ki 3e-3 (or kp 2e-5) made the longitudinal 90 N
  # segment ring at 22-26 Hz (25-31 % RMS, the shoulder's torque ±19 N m); at 40 rad/s
  # (observer, below) it does not, and ki 3e-3 was kept.
  # A derivative on the measured force (filtered 10 ms) damps that mode, and the
  # integral can go up: from-2 s force L 60/90/60; T 60/90 % (friction cone, below):
  #   ki 3e-3                   0.45/0.52/0.60; 0.66/1.01
  #   ki 3.5e-3                 0.42/0.75/3.50; 0.63/0.92   (rings, L 60 N b)
  #   ki 3.5e-3, kd 1e-7        0.40/0.47/0.51; 0.61/0.89
  #   ki 3.5e-3, kd 2e-7        0.40/0.47/0.52; 0.62/0.90
  #   ki 4e-3,   kd 1e-7        0.36/0.48/0.58; 0.60/0.81   adopted; seed 5: 0.42/0.41/
  #                             0.57; 0.56/0.85; seed 6: 0.51/0.45/0.81; 0.61/0.73
  #   ki 5e-3,   kd 1e-7 / 2e-7 ring (L 90 N 24 % / 11 %)
  #   ki 4.5e-3, kd 1e-7        rings (L 90 / 60 N b 11.7 / 17.2 %), with the tool-path
  #                             and sliding changes below (T 60/90 0.50/0.59 %)
  # A notch at 24 Hz (Q 1) on the measured force, to take the loop's gain out at the
  # mode, with ki 5e-3 / 6e-3: the mode, hidden from the derivative, grew on its own
  # (22-114 N at the first press); not kept.
  kp_m_per_N: 1.0e-5
  ki_m_per_Ns: 4.0e-3
  kd_m_s_per_N: 1.0e-7
  # A second integrator on the integral part of k (a type-2 loop): where the tool climbs
  # onto or off the fouling patch k must move ~3 mm in 0.6 s, and a PI lags such a ramp
  # by rate / ki (9 mm/s / 4e-3 = 2.2 N, the 2 % band is 1.8 N). Measured (from-2 s force
  # L 60/90/60; T 60/90 %, T 90 N settle_s; seeds 4 / 5 / 6 / 7 for 3.5):
  #   none     0.39/0.46/0.51; 0.52/0.65  4.6 s (seed 5 4.7, 6 11.5, 7 12.0 s)
  #   1 rad/s  0.38/0.39/0.50; 0.48/0.58  4.6 s
  #   2.5      0.35/0.34/0.51; 0.40/0.50  0.8 s (seed 5 4.6, 6 11.9, 7 11.9 s)
  #   3.5      0.36/0.32/0.52; 0.38/0.46  0.8 s; seed 5 0.32/0.31/0.51; 0.45/0.48 0.8 s;
  #            seed 6 0.33/0.30/0.60; 0.42/0.46 0.8 s; seed 7 0.34/0.25/0.62; 0.41/0.50
  #            11.8 s (a 2.2 N dip at the second edge)
  double_integral_corner_rad_per_s: 3.5
  # Measured, not adopted: the second integrator along the path
  # (double_integral_reference_speed_mps 0.02, so its ramp stops with the path; seed 7,
  # with the 10 ms friction filter and the friction feed-forward): the press, where
  # it then stands, settles later (L 60 a 0 -> 0.93 s, T 60 0 -> 1.31 s), T 90 the same
  # (0.81 s), from-2 s 0.33/0.21/0.48; 0.42/0.45 against 0.33/0.21/0.49; 0.40/0.47.
  # The force the loop regulates: |F| / sqrt(1 + mu^2) while the tool slides (mu adapted
  # from a 0.3 prior), not the seed's force along the planned tool axis a_j. Where the
  # real surface turns away from a_j by theta (the fouling patch's edges, the dent; the
  # tool axis comes from a stereo scan) the friction leaks into the force along a_j as
  # mu N sin(theta): on the default run that projection, not the loop, was most of the
  # normal-force error (force along a_j against the setpoint 0.35-0.98 %, the normal
  # force 0.39-1.65 %). Measured, full runs (from-2 s force L 60/90/60; T 60/90 %;
  # ki 3e-3, no kd):
  #   along a_j (seed)      0.39/0.86/1.00; 1.11/1.66   seed 5: 0.66/0.75/0.80; 0.80/1.40
  #   friction cone         0.45/0.52/0.60; 0.66/1.01   seed 5: 0.51/0.48/0.51; 0.60/0.97
  #   same, prior 0.2 / 0.4 0.91/0.54/0.59; 0.66/1.01 / 0.94/0.53/0.60; 0.66/1.01
  #                         (mu learnt over the first segment: 0.24 / 0.37 at 31 s,
  #                         0.28 / 0.32 at 36 s, 0.29 for both from 42 s)
  # mu adapts at the rate of the sliding weight: adapting at full rate whenever the
  # ratio was above its band's low end took the path start's stick in (0.30 -> 0.275).
  # Tried with the tool's sliding direction from
  # the kinematics instead (friction removed along it): the INS's vehicle velocity put
  # the direction 3 deg off (median), as much as the tilt it was to correct.
  friction_cone: true
  # While the path runs at >= 1 cm/s, once the force has shown the tool sliding it is
  # taken as sliding: where the real surface turns away from a_j (the fouling's edges)
  # the friction and the tilt cancel in the force's ratio on one side of the turn, and
  # the measure had fallen back to the force along a_j there (+1.9 N at 94.1 s with
  # 20 mm transverse normals; w 0.67 with 10 mm). Measured (T 60/90 N from-2 s, the
  # 90 N segment's settle_s; L unchanged): from the ratio alone 0.52/0.70 %, 11.6 s;
  # with the path speed 0.52/0.65 %, 4.6 s (one 2.0 N dip at the first edge left).
  sliding_speed_mps: 0.01
observer:
  # The drives' load-torque observer (and, matched to it, the estimator's model filter).
  # With ki 3e-3 in the force loop (from-2 s force L 60/90/60; T 60/90 %, force
  # estimate L; T %, T 90 N vehicle tilt):
  #   50 rad/s  rings on the longitudinal 90 N segment (above)
  #   45        1.28/1.20/1.93; 1.54/2.88   1.65; 0.92   0.305 deg  (ki 2.5e-3)
  #   40        1.15/1.22/2.02; 1.38/2.75   1.88; 0.98   0.334 deg  (0.282 deg with
  #             stabiliser.feedforward_filter_s 0.02, adopted: 1.16/1.23/1.98; 1.36/2.69)
  #   35        1.18/1.14/1.77; 1.39/2.78   2.04; 1.06   0.372 deg
  # Neither the servo (30 rad/s), a slower stabiliser feed-forward (0.1 s) nor a 20 ms
  # low-pass on k stopped the ring at 50 rad/s. The margin at 40 rad/s is modest: ki
  # 4e-3, or kp 5e-6 with ki 3e-3, ring again (seeds 4-7 at these settings do not).
  bandwidth_radps: 40.0
arm_controller:
  # Measured (observer 50 rad/s, ki 2e-3), not adopted: servo_axial_fraction 0.4 (the
  # servo's stiffness along the tool axis at 40 %, hybrid position/force): with the same
  # force gains about the
  # same run (from-2 s 1.49 / 1.26 / 2.27; 1.90 / 3.14 % against 1.48 / 1.28 / 2.24;
  # 1.79 / 3.08 %); with
  # force_pid.ki_m_per_Ns 2.8e-3 the transverse path gains (1.44 / 2.83 %) but the
  # longitudinal 90 N segment rings at ≈ 25 Hz (14 %), as ki 3e-3 does without it.
  # Measured, not adopted: double_correction_axial_filter_s 3.0 (the correction along
  # the tool axis through a slow filter, leaving that direction to the force loop):
  # longitudinal from-2 s force 1.5 / 1.3 / 2.2 -> 1.1 / 1.0 / 2.1 %, but the
  # transverse 90 N segment 3.1 -> 3.4 % (its last second, the stop at the arc's end,
  # 1.6 -> 3.4 %); 1.0 s: 1.3 / 1.1 / 2.3 %, 1.8 / 3.4 %.
  # Stiffer joint servo (still below the ~40 rad/s where contact chatter starts):
  # the tool follows the path against 20-30 N of friction (lateral rms ~0.8 mm, max ~2 mm).
  servo_natural_frequency_rad_per_s: [38.0, 38.0, 38.0, 38.0, 38.0, 38.0]
  # The Coulomb compensation from v_d through a 10 ms low-pass. Near rest (the end of
  # a path, the dwell) v_d is mostly the double correction's navigation noise, and
  # tanh(v_d / 0.05 rad/s) turned it into up to +-24.7 N m on joint 1: the tool's
  # 22 Hz contact mode grew from 0.2 to 0.4-0.6 N RMS in the dwell, and single samples
  # left the 2 % band there (the last longitudinal segment's settle_s 5.7 s on seeds
  # 4, 6, 7). Measured, 50 s runs (the longitudinal path; from-2 s force L 60/90/60 %,
  # settle_s of L 60 b, deviation RMS / max), seed 4:
  #   none      0.36/0.33/0.52  5.7 s   0.70/1.45 mm   22 Hz in the dwell 0.37-0.44 N
  #   0.01 s    full runs below
  #   0.02 s    0.33/0.25/0.39  0.16 s  0.64/1.39 mm   0.08-0.09 N
  #   0.04 s    0.34/0.24/0.37  0.14 s  0.66/1.43 mm
  #   0.1 s     0.30/0.23/0.37  0.14 s  0.72/1.71 mm
  #   friction_smoothing_speed_rad_per_s 0.2 instead: 0.33/0.24/0.44, 0.11 s, 0.84/2.23 mm
  # Full runs (from-2 s force L 60/90/60; T 60/90 %; settle_s of each; transverse 90 N
  # tilt): 0.02 s: seed 4 0.33/0.25/0.38; 0.41/0.47, T 60 / 90 settle 8.3 / 3.9 s (single
  # samples at the fouling's edges, 2.0 N); seed 5 T 90 3.1 s; seed 7 T 90 11.9 s.
  # 0.01 s: seed 4 0.35/0.27/0.45; 0.38/0.46, every segment settled (<= 0.8 s); seed 6
  # 0.32/0.27/0.49; 0.44/0.46, all settled; seed 7 T 90 11.8 s, tilt 0.304 deg (with
  # trajectory.friction_feedforward_coefficient below: all settled, 0.280 deg).
  friction_reference_filter_s: 0.01
trajectory:
  # The stabiliser's fast feed-forward (the contact wrench predicted from the set force)
  # includes the sliding friction, mu F* along the path's motion: 27 N at 90 N, about a
  # third of the arm's push on the vehicle, which the predicted wrench had left to the
  # estimate's slow part. Where the barrel's normal turns 23 deg at the fouling's edge
  # (seed 7, transverse 90 N, 101.6-102.4 s) the arm's moment on the vehicle went
  # 30 -> 60 N m in 0.7 s. The arm's own force feed-forward keeps F* a
  # (friction_feedforward_arm false): with it too (friction filter 0.02 s, seed 4) the
  # transverse 90 N segment got worse (from-2 s 0.47 -> 0.61 %, settle 3.9 -> 12.8 s).
  # Measured, full runs with the 10 ms friction filter (from-2 s force L 60/90/60; T
  # 60/90 %; the transverse 90 N segment's settle_s and tilt), without -> with:
  #   seed 4  0.35/0.27/0.45; 0.38/0.46  0.8 s  0.289 deg -> 0.33/0.27/0.43; 0.38/0.48  0.8 s  0.250 deg
  #   seed 7  0.33/0.21/0.50; 0.42/0.50 11.8 s  0.304 deg -> 0.33/0.21/0.49; 0.40/0.47  0.8 s  0.280 deg
  #   seed 5  with: 0.31/0.26/0.45; 0.46/0.47  0.8 s  0.251 deg
  friction_feedforward_coefficient: 0.3
stabiliser:
  feedforward: true
  # The arm's wrench is fed forward as y = w_pred + LPF(w_est - w_pred): the fast part
  # from the contact wrench predicted from the force setpoint (force_estimator
  # .setpoint_lag_s), the slow part from the torque-based estimate. With the estimate
  # alone its low-pass lag was what the roll-soft vehicle felt in the force ramps, and a
  # faster low-pass let its noise through to the tool (vehicle over all contact / tool
  # deviation longitudinal RMS: 0.05 s 8.1 mm, 1.38 deg / 0.98 mm; 0.03 s 6.7 mm,
  # 1.10 deg / 1.08 mm); complementary: 0.03 s 4.8 mm, 0.38 deg / 1.20 mm, at the 90 N
  # segments 0.31 / 0.30 deg (0.04 s: 0.33 / 0.33 deg; 0.05 s: 4.7 mm, 0.45 deg, at
  # 90 N 0.35 / 0.36 deg; 0.08 s: 4.9 mm, 0.64 deg).
  feedforward_from_setpoint: true
  # 0.02 s with the 40 rad/s observer (its estimate is later than at 50 rad/s; 0.03 s
  # let the vehicle tilt 0.334 deg on the transverse 90 N segment, 0.02 s 0.282 deg).
  # 0.01 s once the predicted wrench carried the friction (trajectory above): what is
  # left to the estimate is where the barrel's normal turns at the fouling's edges (the
  # arm's roll moment on the vehicle -51 -> -8 N m in 0.6 s, seed 6, 94.8-95.4 s; the
  # thrusters 3-5 N m behind it for 0.3 s). Measured, full runs (transverse 90 N tilt;
  # from-2 s force L 60/90/60; T 60/90 %; deviation max L / T), 0.02 -> 0.01 s:
  #   seed 4  0.250 -> 0.231 deg  0.33/0.27/0.43; 0.38/0.48 -> 0.32/0.27/0.44; 0.38/0.45  1.36/1.69 -> 1.41/1.60 mm
  #   seed 5  0.251 -> 0.236 deg  0.31/0.26/0.45; 0.46/0.47 -> 0.30/0.26/0.47; 0.46/0.44  1.18/1.87 -> 1.22/1.86 mm
  #   seed 6  0.297 -> 0.263 deg  0.32/0.27/0.49; 0.40/0.42 -> 0.32/0.27/0.50; 0.39/0.41  1.38/1.62 -> 1.29/1.65 mm
  #   seed 7  0.280 -> 0.270 deg  0.33/0.21/0.49; 0.40/0.47 -> 0.38/0.22/0.49; 0.39/0.45  1.90/1.65 -> 1.35/1.61 mm
  # (every segment settled within 0.81 s both ways).
  feedforward_filter_s: 0.01
  feedforward_lead_s: 0.1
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
    force_ramp_s: 0.1  # short blend: little of the next level leaks into a segment's end
    line_length_m: 0.30  # the tip sphere (r 25 mm) stays clear of the hoops' flanks
    # The stereo scan's noise, followed point by point, put ±1 mm of ripple into the
    # commanded path on the plain barrel (against a contact stiffness of ~75 N/mm at
    # 90 N) and 1.6 deg RMS into the tool axis. Each hit is moved onto a quadric fitted
    # to the scan within 20 mm, the normal is averaged over 20 mm, and the B-spline may
    # leave the points by 0.5 mm RMS (2 mm at most, so the fouling's edges stay).
    # Measured on the full run against the point-by-point path (fit 0, 10 mm normals,
    # 0.05 / 0.15 mm spline): longitudinal deviation 0.83 / 2.0 -> 0.58 / 1.2 mm,
    # transverse 1.04 / 2.2 -> 0.93 / 2.0 mm, force estimate 1.9 / 1.2 -> 1.5 / 0.9 %.
    surface_fit_radius_m: 0.02
    normal_smoothing_radius_m: 0.02
    smoothing_rms_m: 5.0e-4
    smoothing_max_error_m: 2.0e-3
    # The tip sphere dropped onto the scan along each a_j (a ball-end cutter's "drop
    # cutter"), not put at T_j - r a_j: that offset cut into the scan where the quadric
    # fit rounds the fouling's convex edge off and a_j leans off the slope (2.9 mm deep
    # on the transverse arc; its planned sphere then 3.2 mm into the real barrel against
    # 1.3 mm elsewhere). Measured, full runs with the orientation spline (PathConfig's
    # default now; from-2 s force L 60/90/60; T 60/90 %, T 90 N tilt):
    #   slerped orientation, offset        0.36/0.48/0.58; 0.60/0.81  0.283 deg  T 60 settles in 11.0 s
    #   orientation spline, offset         0.35/0.47/0.57; 0.50/0.73  0.277 deg  0 s
    #   orientation spline, dropped sphere 0.39/0.46/0.51; 0.52/0.70  0.277 deg  0 s
    #     seed 5: 0.42/0.41/0.56; 0.49/0.69 (before: 0.42/0.42/0.57; 0.56/0.85)
    #     seed 6: 0.50/0.39/0.73; 0.47/0.63, tilt 0.298 deg (0.51/0.45/0.81; 0.61/0.73, 0.310)
    tool_envelope: scan
  - name: transverse
    kind: barrel_transverse
    segment_forces_N: [60.0, 90.0]
    # Across the middle. The rehearsal (planning/rehearsal.py, converged at every
    # sample as the controller is) finds no roll of the cranked tool for which the
    # wrist stays off q5 = 0 over the whole arc, so it picks the start from which the
    # wrist passes near it smoothly (largest joint step 0.12 rad per 5 mm). At axial
    # -0.05 m the same rehearsal whips q4 and q6 round by 1.8 rad per 5 mm against
    # q6's limit: the default run survived it (deviation 0.89 / 2.03 mm), a run with
    # noise-free navigation lost the path by 14 cm. The fouling patch is centred on it.
    axial_position_m: 0.0
    arc_span_rad: 1.6  # ±46° over the top: at ±57° (2.0 rad) the wrist reaches its limits
    surface_fit_radius_m: 0.02  # as for the longitudinal path
    # 10 mm (not 20): the tool axis follows the fouling patch's 6 mm edges (a 21 mm
    # cosine taper) closely enough that the force stays normal to them: with 20 mm the
    # tool axis was up to 10 deg off the patch normal there (T 60/90 N from-2 s 0.57 /
    # 2.29 %, tilt 0.364 deg); with 10 mm 0.89 / 1.50 %, 0.293 deg; fitting the
    # quadric within 10 mm as well changed nothing (0.90 / 1.52 %). (Measured on the
    # first refined mesh, 7fbcb74; the adopted one, without sliver lines: 1.11 / 1.66 %.)
    normal_smoothing_radius_m: 0.01
    smoothing_rms_m: 5.0e-4
    smoothing_max_error_m: 2.0e-3
    # As for the longitudinal path. Normals over 20 / 30 mm with it (the tool axis turns
    # 2.5 / 4.5 times slower across the fouling's edges, the sphere's centre no longer
    # whipped round them): T 0.45 / 0.46 % at 60 N but 1.27 / 1.67 % at 90 N, the axis
    # up to 9 deg off the real normal there.
    tool_envelope: scan
output:
  transient_s: 0.0
