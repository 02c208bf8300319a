plugin_dir: ""
tracking: {max_age_s: 0.5, twist_window: 5, refine_only_when_tracked: false}
residual_flag_factor: 3.5
solver_options:
  ml_refine: {motion: history, max_iterations: 20, function_tolerance: 1e-12, loss: huber, loss_scale: 2,
              derivatives: analytic, backend: ceres, joint_min_receivers: 5}
  penalty_lm: {distance_penalty: 1.0, orthogonality_penalty: 1.0, max_iterations: 50, linear_solver: dense_qr}
  linear_lsq: {min_conditioning: 1e-6, range_tolerance: 0.01, max_triples: 4}
  bearing_svd: {variant: weighted, max_svds: 4, weight_tol: 1e-9, height_m: 1.0}
  ipopt_so3: {tol: 1e-8, max_iterations: 30, verbose: false}
  closed_form_3pt: {max_triples: 10, collinear_sine: 0.01, use_twist: true, tie_factor: 2}
transmitters:
  - id: 7
    rev_per_s: 25.5
    omega_tolerance: 0.01
    planes:
      - {a: 0.0, b: -0.79452674, c: 0.60722917, d: 0.0}
      - {a: -0.81989998, b: 0.00766409, c: 0.57245549, d: 0.0027458}
    elevation_limits_deg: [-45, 45]
    sigma_arcsec: 5
    height_m: 1.2
    chain: [linear_lsq, penalty_lm, ipopt_so3, bearing_svd, ml_refine]
    solver_options:
      ml_refine: {motion: joint}
landmarks:
  - {id: 10, x: 1, y: 2, z: 3}
  - {id: 11, x: -1, y: 0.5, z: 2}
  - {id: 12, x: 0, y: 0, z: 0}
  - {id: 13, x: 4, y: 4, z: 1}
node:
  name: fuzz_node
  domain_id: 5
  topic_prefix: "x/"
  qos_file: ""
  profiles: {participant: p, timing_reader: tr, pose_writer: pw, health_writer: hw}
  dispatch: worker
  queue_depth: 4
  max_hits: 32
  max_strobe_spread_ns: 500
  health_period_s: 0.5
  timing_deadline_s: 0
  prewarm_lead_s: 0
  log_level: warn
