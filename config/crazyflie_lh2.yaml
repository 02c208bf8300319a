# A Crazyflie 2.1 with its Lighthouse deck (four photodiodes) in a room lit by
# two Lighthouse v2 base stations (docs/bodies.md).
#
# Calibrated by
#   lps_calibrate --input-format cflog --config config/crazyflie_lh2_client.yaml \
#     --input lh2_kalman_flight/log00 --more-input lh2_crossingBeam_move/log00 \
#     --out-config config/crazyflie_lh2.yaml
# from two recordings of the Lighthouse v2 positioning dataset
# (bench/lighthouse/REPORT.md), starting from the Crazyflie client's
# geometry (crazyflie_lh2_client.yaml): 4972 epochs, residual RMS 0.239 mrad.
# Station 0 is held: it defines the frame (the client's Lighthouse world
# frame, z up); position/rotation sigmas are the calibration's 1-sigma. The
# factory terms are the stations' own.
#
# Then set by hand, as bench/lighthouse/REPORT.md explains:
# - sigma_mrad 0.5 (the calibration's residual is 0.23-0.24 mrad over the
#   hits it fitted; elsewhere in the room the model is off by more);
# - imu.acc_q 1 (a carried or flown deck's accelerometer holds far less than
#   its noise says: vibration, the held-over-a-step motion model);
# - the tracker's timing, standing-still and floor settings below.
#
# Units: metres, radians unless a key says otherwise.
geometry: fixed_transmitters
log_latency_s: 0
fixed_transmitters:
  - id: 0
    model: lighthouse2
    period_s: 0.0199375
    sigma_mrad: 0.5
    origin: [-2.6889297962188721, -0.36683076620101929, 3.1267440319061279]
    rotation:
      - [0.81633662414627983, -0.030541594667307031, 0.57676834784221054]
      - [-0.00044263399573634885, 0.99856755839546385, 0.053503601703696099]
      - [-0.57757624618105718, -0.043932246872882066, 0.8151537508544624]
    sweep_phase_deg: [119.99999999999999, 239.99999999999997]
    use_factory_terms: true
    angle_model: firmware
    calibration:
      - {phase: 0, tilt: -0.05206298828125, curve: -0.3642578125, gibmag: -0.00072765350341796875, gibphase: 2.6796875, ogeemag: -0.292236328125, ogeephase: 1.2177734375}
      - {phase: 0.00321197509765625, tilt: 0.049652099609375, curve: 0.416015625, gibmag: -0.0016145706176757812, gibphase: 1.0244140625, ogeemag: -0.282470703125, ogeephase: 2.009765625}
  - id: 1
    model: lighthouse2
    period_s: 0.019979166666666666
    sigma_mrad: 0.5
    origin: [0.3523169041011821, -3.1947834931964891, 3.1345249080917199]
    rotation:
      - [-0.019083762602737142, -0.99849706011993, -0.051375392327257963]
      - [0.77530446273646747, -0.047223936674459122, 0.6298197280697746]
      - [-0.63129929515709138, -0.027812240773155972, 0.7750404371368862]
    position_sigma_mm: 2.2606266975420692
    rotation_sigma_mrad: 0.5
    sweep_phase_deg: [119.99999999999999, 239.99999999999997]
    use_factory_terms: true
    angle_model: firmware
    calibration:
      - {phase: 0, tilt: -0.047821044921875, curve: -0.007396697998046875, gibmag: 0.004718780517578125, gibphase: 0.08355712890625, ogeemag: -0.45947265625, ogeephase: 0.798828125}
      - {phase: -0.003292083740234375, tilt: 0.043365478515625, curve: 0.223388671875, gibmag: 0.0021495819091796875, gibphase: 1.2353515625, ogeemag: -0.443603515625, ogeephase: 1.6962890625}
bodies:
  - id: 1
    name: crazyflie
    sensors:
      - [-0.014999999999999999, 0.0074999999999999997, 0]
      - [-0.014999999999999999, -0.0074999999999999997, 0]
      - [0.014999999999999999, 0.0074999999999999997, 0]
      - [0.014999999999999999, -0.0074999999999999997, 0]
    imu:
      gyro_sigma_rad_s: 0.02
      use_accelerometer: true
      acc_q: 1
      acc_bias_sigma: 0.20000000000000001
      acc_bias_walk: 0.001
      rotation:
        - [1, 0, 0]
        - [0, 1, 0]
        - [0, 0, 1]
tracker:
  q_accel: 2
  q_ang_accel: 5
  gate_probability: 0.99990000000000001
  max_gap_s: 0.29999999999999999
  max_position_sigma_m: 0.02
  init_window_s: 0.029999999999999999
  init_velocity_sigma: 3
  init_rate_sigma: 10
  iterations: 3
  min_hits: 4
  lost_revolutions: 5
  manoeuvre_position_sigma: 0.002
  manoeuvre_velocity_sigma: 0.5
  hit_time_sigma_s: 0.003
  hit_time_jitter_s: 0.002
  still_window_s: 0.3
  still_gyro_rad_s: 0.050000000000000003
  still_acc_m_s2: 0.29999999999999999
  still_velocity_sigma: 0.002
  still_acc_q: 0.050000000000000003
  position_floor_m: 0.001
