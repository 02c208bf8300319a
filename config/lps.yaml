# LPS reference configuration: the wMPS paper's hardware (Huang et al., IEEE TIM
# 2015) as transmitter 1 and its six surveyed landmarks as receivers 1-6
# (DESIGN.md §1). Every tool uses this file when no --config is given.
#
# Units: metres, radians unless a key says otherwise (_deg, _arcsec, _s).

# plugin_dir: ""          # default: <bin>/../lib/lps/plugins (build tree and install alike)

tracking:
  max_age_s: 0.2          # a previous pose younger than this seeds iterative solvers (wMPS eq. 30)
  twist_window: 5         # revolutions over which the velocity is smoothed for motion models

residual_flag_factor: 5   # residual RMS above 5 sigma => status HIGH_RESIDUAL (pose kept, flagged)

transmitters:
  - id: 1
    rev_per_s: 30                 # omega = 60 pi rad/s
    omega_tolerance: 0.001        # use the speed measured from strobes when within 0.1 % of nominal
    planes:                       # n . P_b + d = 0 at the strobe; d in metres (the paper's d2 is 2.7458 mm)
      - {a: 0.0,         b: -0.79452674, c: 0.60722917, d: 0.0}
      - {a: -0.81989998, b: 0.00766409,  c: 0.57245549, d: 0.0027458}
    elevation_limits_deg: [-60, 60]
    sigma_arcsec: 2               # scanning-angle accuracy (1 sigma)
    chain: [closed_form_3pt]

landmarks:
  - {id: 1, x: 6.610839, y: 0.129120, z: 0.952740}
  - {id: 2, x: 4.719442, y: 1.728299, z: 2.153040}
  - {id: 3, x: 4.723476, y: 2.703185, z: 2.150540}
  - {id: 4, x: 4.724948, y: 4.671676, z: 2.144130}
  - {id: 5, x: 4.719113, y: 5.831355, z: 2.150470}
  - {id: 6, x: 6.604870, y: 6.478240, z: 1.601700}
