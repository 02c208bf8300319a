# LPS reference configuration: the wMPS paper's hardware (Huang et al., IEEE TIM
# 2015) as transmitter 1 and its six surveyed landmarks as receivers 1-6
# (docs/model.md). Every tool uses this file when no --config is given.
#
# Units: metres, radians unless a key says otherwise (_deg, _arcsec, _s).

# plugin_dir: ""          # default: <bin>/../lib/lps/plugins (build tree and install alike)

tracking:
  # tracker: follow the trajectory over revolutions (docs/tracking.md); the
  # chain below only starts a track (start-up, after a gap, after a jump).
  # chain: every revolution through the chain alone (the keys max_age_s ...
  # refine_only_when_tracked below).
  estimator: tracker
  tracker:                # all optional; the defaults, tuned on the motion classes of docs/tracking.md
    q_lin_jerk: 0.015     # m^2/s^5, white-noise jerk density: larger follows manoeuvres faster but averages less
    q_ang_jerk: 0.015     # rad^2/s^5, the same for rotation
    gate_probability: 0.9999       # per-hit gate (two-sided, 1 dof: 3.9 sigma of the predicted innovation)
    nis_probability: 0.9999        # a revolution whose NIS is above this chi^2 quantile is a manoeuvre or a lost track
    soft_nis_probability: 0.95     # NIS above this quantile: also try the manoeuvre models, kept if more likely
    manoeuvre_prior: 0.05          # prior probability of a manoeuvre in a revolution (the likelihood-ratio threshold)
    accel_step_sigma: 0.5          # m/s^2, the acceleration-step manoeuvre: jump of the acceleration at the strobe
    ang_accel_step_sigma: 0.5      # rad/s^2, the same for the angular acceleration
    manoeuvre_inflation: 1000      # process-noise factor of the last-resort manoeuvre (neither nominal nor step fits)
    manoeuvre_min_gated: 3         # this many gated hits (and >= 25 %): the revolution is not explained
    max_gap_s: 0.5                 # a revolution this long after the previous one starts a new track
    max_position_sigma_m: 0.001    # OK only when the pose's per-axis 1-sigma is at most these
    max_rotation_sigma_rad: 0.001
    min_ok_hits: 4                 # OK needs this many accepted hits in the revolution
    min_track_revolutions: 3       # OK from the 3rd revolution of a track on (the seeded one is the 1st)
    lost_fraction: 0.5             # more hits than this fraction gated (of >= lost_min_hits) even after the retry: lost
    lost_min_hits: 6
    lost_unexplained_revolutions: 3  # this many unexplained revolutions in a row (flagged each): lost
    iterations: 3                  # Gauss-Newton iterations per revolution (init_iterations when starting a track)
    init_iterations: 10
    init_position_sigma_m: 0.05    # a new track's prior: the seed pose's 1-sigma, and the motion's (started at zero)
    init_rotation_sigma_rad: 0.05
    init_velocity_sigma: 1.5       # m/s
    init_rate_sigma: 2.0           # rad/s
    init_accel_sigma: 2.0          # m/s^2
    init_ang_accel_sigma: 5.0      # rad/s^2
  max_age_s: 0.2          # a previous pose younger than this seeds iterative solvers (wMPS eq. 30)
  twist_window: 3         # revolutions over which the velocity is fitted (least-squares line) for motion models
  refine_only_when_tracked: false  # true: tracked revolutions run only the chain's last stage from the prediction
                                   # (full chain on failure or flag); the chain at 30 Hz 78 -> 53 us (bench/README.md)

residual_flag_factor: 5   # residual RMS above 5 sigma => status HIGH_RESIDUAL (pose kept, flagged)

solver_options:           # defaults for every transmitter (a transmitter's own solver_options override)
  ml_refine:
    motion: joint         # estimate the yaw rate from each revolution; v from tracking (see plugins/ml_refine)

transmitters:
  - id: 1
    rev_per_s: 30                 # omega = 60 pi rad/s
    omega_tolerance: 0.001        # use the speed measured from strobes when within 0.1 % of nominal
    planes:                       # n . P_b + d = 0 at the strobe; d in metres (the paper's d2 is 2.7458 mm)
      - {a: 0.0,         b: -0.79452674, c: 0.60722917, d: 0.0}
      - {a: -0.81989998, b: 0.00766409,  c: 0.57245549, d: 0.0027458}
    elevation_limits_deg: [-60, 60]
    sigma_arcsec: 2               # scanning-angle accuracy (1 sigma)
    chain: [closed_form_3pt, ml_refine]   # default 6-DoF chain: closed form seeds the maximum-likelihood refinement
                                          # (with estimator: tracker, it seeds the tracker)

landmarks:
  - {id: 1, x: 6.610839, y: 0.129120, z: 0.952740}
  - {id: 2, x: 4.719442, y: 1.728299, z: 2.153040}
  - {id: 3, x: 4.723476, y: 2.703185, z: 2.150540}
  - {id: 4, x: 4.724948, y: 4.671676, z: 2.144130}
  - {id: 5, x: 4.719113, y: 5.831355, z: 2.150470}
  - {id: 6, x: 6.604870, y: 6.478240, z: 1.601700}

# The DDS node (lps_node, lps_sim_pub, lps_echo). Topics <topic_prefix>timing,
# pose, health, truth. QoS profiles from qos_file (relative to this file).
node:
  name: lps_node
  domain_id: 0
  topic_prefix: "lps/"
  qos_file: lps_qos.xml
  # inline: solve on the DDS receive thread (lowest latency; one core for all
  # transmitters; bench/README.md). worker: one solver thread per transmitter
  # with a bounded queue (parallel; a thread wake-up per revolution).
  dispatch: inline
  queue_depth: 2                  # worker dispatch: revolutions queued per transmitter; older ones are dropped and counted
  max_hits: 64                    # more hits in one timing sample => INVALID_INPUT
  max_strobe_spread_ns: 1000      # the hits of one sample must share the strobe t0
  health_period_s: 1.0
  # A transmitter that sends nothing for this long misses a timing deadline
  # (Health requested_deadline_missed, logged); about 1.5 revolutions at
  # 30 rev/s. Checked by the node, not by a DDS deadline (lps_qos.xml). 0 = off.
  timing_deadline_s: 0.05
  # Pre-warming: this long before a transmitter's next revolution is due, a
  # twin of its chain solves the previous revolution, so that the real solve
  # finds the caches warm (1 transmitter x 30 Hz: chain 76-81 -> 30-39 us at
  # the median; bench/README.md). Skipped when other solves keep the caches
  # warm anyway (many transmitters) and for chains slower than half the lead.
  # 0 = off.
  prewarm_lead_s: 0.001
  # Flood guard: a transmitter's samples arriving faster than this many times
  # its revolution rate, sustained, are dropped before any work
  # (bursts of 32 pass: a publisher catching up after a 1 s stall; with 8,
  # the overloaded 100-transmitter soak lost 442 of 1.77 M). Counted in
  # health as dropped_over_rate: a source replaying or
  # flooding one id costs the other transmitters nothing (tests/node_fault_flood.sh:
  # without it, a 10 kHz flood on one id cost another transmitter 5 % of its
  # revolutions in inline dispatch). 0 = off.
  max_rate_factor: 3
  log_level: info
  # ROS 2 output (docs/ros2.md): uncomment to also publish each OK pose as
  # geometry_msgs/msg/PoseWithCovarianceStamped on <namespace>/tx<id>/pose,
  # the tracker's twist on <namespace>/tx<id>/twist and, optionally, /tf.
  # ros2:
  #   namespace: /lps
  #   frame_id: map                 # LPS's navigation frame N
  #   child_frame_id: lps_tx{id}    # the transmitter's frame ({id}: its id)
  #   publish_twist: true
  #   publish_tf: false
  #   imu_input: true               # sensor_msgs/Imu on <namespace>/tx<id>/imu: the tracker's gyro
  # DDS Security (docs/security.md): uncomment to authenticate every
  # participant (PKI-DH), enforce signed governance and permissions
  # (Access-Permissions) and encrypt (AES-GCM-GMAC). Paths are relative to
  # this file; `bash scripts/make_demo_pki.sh pki` makes a demo set. lps_sim_pub
  # and lps_echo read this section too; --security-dir DIR gives each its
  # own identity.
  # security:
  #   identity_ca: pki/identity_ca.pem
  #   identity_certificate: pki/node/cert.pem
  #   private_key: pki/node/key.pem
  #   permissions_ca: pki/permissions_ca.pem
  #   governance: pki/governance.p7s
  #   permissions: pki/node/permissions.p7s
