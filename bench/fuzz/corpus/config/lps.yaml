# LPS reference configuration: the wMPS paper's hardware (Huang et al., IEEE TIM
# 2015) as transmitter 1 and its six surveyed landmarks as receivers 1-6
# (docs/model.md). Every tool uses this file when no --config is given.
#
# Units: metres, radians unless a key says otherwise (_deg, _arcsec, _s).

# plugin_dir: ""          # default: <bin>/../lib/lps/plugins (build tree and install alike)

tracking:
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
  log_level: info
