tracking: {max_age_s: 0.2, twist_window: 3, refine_only_when_tracked: true}
residual_flag_factor: 5
transmitters:
  - id: 1
    omega_rad_s: 188.49555921538757
    planes:
      - {a: 0.0, b: -0.79452674, c: 0.60722917, d: 0.0}
      - {a: -0.81989998, b: 0.00766409, c: 0.57245549, d: 0.0027458}
    chain: closed_form_3pt
landmarks:
  - {id: 1, x: 6.610839, y: 0.129120, z: 0.952740}
  - {id: 2, x: 4.719442, y: 1.728299, z: 2.153040}
  - {id: 3, x: 4.723476, y: 2.703185, z: 2.150540}
