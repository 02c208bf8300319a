# A Crazyflie 2.1 with its Lighthouse deck (four photodiodes) in a room lit by
# two Lighthouse v2 base stations (docs/bodies.md).
#
# The station poses and factory terms below are what the Crazyflie's client
# estimated (its system configuration, in the Lighthouse world frame). That
# geometry is several centimetres off: it is the starting point of the
# calibration that wrote crazyflie_lh2.yaml (`lps_calibrate --input-format
# cflog`), which is the configuration to use.
#
# Units: metres, radians unless a key says otherwise.
geometry: fixed_transmitters
# The deck logs a revolution's angles this long after the revolution ends.
log_latency_s: 0.0

fixed_transmitters:
  - id: 0
    model: lighthouse2
    period_s: 0.0199375   # 957000 / 48 MHz, as its revolutions in the logs show
    sigma_mrad: 0.5
    origin: [-2.688929796218872, -0.3668307662010193, 3.126744031906128]
    rotation:   # station frame -> world, row-major
      - [0.8163366317749023, -0.030541595071554184, 0.5767683386802673]
      - [-0.0004426349769346416, 0.9985675811767578, 0.053503602743148804]
      - [-0.5775762796401978, -0.043932247906923294, 0.8151537775993347]
    calibration:   # factory terms per sweep
      - {phase: 0.0, tilt: -0.05206298828125, curve: -0.3642578125, gibmag: -0.0007276535034179688, gibphase: 2.6796875, ogeemag: -0.292236328125, ogeephase: 1.2177734375}
      - {phase: 0.00321197509765625, tilt: 0.049652099609375, curve: 0.416015625, gibmag: -0.0016145706176757812, gibphase: 1.0244140625, ogeemag: -0.282470703125, ogeephase: 2.009765625}
  - id: 1
    model: lighthouse2
    period_s: 0.019979166666666666   # 959000 / 48 MHz, as its revolutions in the logs show
    sigma_mrad: 0.5
    origin: [0.2953670918941498, -3.167396306991577, 3.1518430709838867]
    rotation:   # station frame -> world, row-major
      - [0.00020818892517127097, -0.9980044364929199, -0.06314316391944885]
      - [0.7682245373725891, -0.040263403207063675, 0.638913094997406]
      - [-0.6401804685592651, -0.0486411415040493, 0.7666831612586975]
    calibration:   # factory terms per sweep
      - {phase: 0.0, tilt: -0.047821044921875, curve: -0.007396697998046875, gibmag: 0.004718780517578125, gibphase: 0.08355712890625, ogeemag: -0.45947265625, ogeephase: 0.798828125}
      - {phase: -0.003292083740234375, tilt: 0.043365478515625, curve: 0.223388671875, gibmag: 0.0021495819091796875, gibphase: 1.2353515625, ogeemag: -0.443603515625, ogeephase: 1.6962890625}

bodies:
  - id: 1
    name: crazyflie
    sensors:   # deck photodiodes s0..s3 in the body frame (m)
      - [-0.015,  0.0075, 0.0]
      - [-0.015, -0.0075, 0.0]
      - [ 0.015,  0.0075, 0.0]
      - [ 0.015, -0.0075, 0.0]
    imu:
      gyro_sigma_rad_s: 0.02
