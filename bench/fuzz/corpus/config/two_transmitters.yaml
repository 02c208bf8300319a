# Two transmitters with the wMPS paper's hardware (docs/model.md) sweeping the
# same six landmarks, each with its own solver chain: the live demo's and the
# node tests' example of many transmitters (keyed instances of lps/timing and
# lps/pose). Edit a chain and send SIGHUP to lps_node to swap it at run time.

tracking:
  max_age_s: 0.2
  twist_window: 3

residual_flag_factor: 5

# The refinement estimates the motion over the revolution jointly (a moving robot).
solver_options:
  ml_refine: {motion: joint}

transmitters:
  - id: 1
    rev_per_s: 30
    omega_tolerance: 0.001
    planes:
      - {a: 0.0,         b: -0.79452674, c: 0.60722917, d: 0.0}
      - {a: -0.81989998, b: 0.00766409,  c: 0.57245549, d: 0.0027458}
    elevation_limits_deg: [-60, 60]
    sigma_arcsec: 2
    chain: [closed_form_3pt, ml_refine]
  - id: 2
    rev_per_s: 30
    omega_tolerance: 0.001
    planes:
      - {a: 0.0,         b: -0.79452674, c: 0.60722917, d: 0.0}
      - {a: -0.81989998, b: 0.00766409,  c: 0.57245549, d: 0.0027458}
    elevation_limits_deg: [-60, 60]
    sigma_arcsec: 2
    chain: [closed_form_3pt, penalty_lm, ml_refine]

landmarks:
  - {id: 1, x: 6.610839, y: 0.129120, z: 0.952740}
  - {id: 2, x: 4.719442, y: 1.728299, z: 2.153040}
  - {id: 3, x: 4.723476, y: 2.703185, z: 2.150540}
  - {id: 4, x: 4.724948, y: 4.671676, z: 2.144130}
  - {id: 5, x: 4.719113, y: 5.831355, z: 2.150470}
  - {id: 6, x: 6.604870, y: 6.478240, z: 1.601700}

node:
  name: lps_node
  domain_id: 0
  topic_prefix: "lps/"
  qos_file: lps_qos.xml
  queue_depth: 2
  health_period_s: 1.0
  log_level: info
