// The Lighthouse v2 base station: one rotor about the station's z axis
// carrying two fan planes through the axis, tilted by t = -pi/6 (sweep 0) and
// +pi/6 (sweep 1); x points out of the station; no strobe.
//
// For a point q = (x, y, z) in the station frame the ideal sweep angle is
//   alpha(t) = atan2(y, x) + asin(z tan(t) / hypot(x, y)),
// the rotor angle at which the plane of tilt t passes through q. In LPS's
// plane model (lps/model.h) that is the plane n = (0, -cos t, -sin t), d = 0
// at rotor angle 0: HitAngle gives the same angle (tests/lighthouse_test.cpp).
//
// Each station carries factory calibration terms per sweep; the station
// measures the raw angle
//   alpha_raw = alpha(t - tilt) - phase + gibmag cos(atan2(y, x) + gibphase),
// the model of the Crazyflie firmware's lighthouseCalibrationMeasurementModelLh2
// (FirmwareModel: curve and ogee are not applied there). The gib term
// depends on the azimuth, so a calibrated sweep is not a plane.
//
// The full model (kFull) also bends each fan plane by the curve and ogee
// terms, as libsurvive's reproject_axis_gen2 does: with
//   Y = pi/6 + tilt (sweep 0) or tilt - pi/6 (sweep 1), a = tan(Y) z / hypot(x, y),
//   e = asin(z / (|q| cos Y)) (the elevation in the plane),
//   (m, m') = the polynomial series of libsurvive in e,
//   k = curve + ogeemag sin(atan2(y, x) - asin(a) + ogeephase),
//   a' = a + m k / (cos Y - m' k sin Y),
// the angle is atan2(y, x) - asin(a') - phase + gibmag cos(atan2(y, x) + gibphase).
// With curve = ogeemag = 0 the two models are the same.
//
// RawAngle is templated on the scalar type so that the same expression is
// differentiated by ceres::Jet in the tracker and the calibration.
#pragma once

#include <lps/types.h>

#include <cmath>

namespace lps::lh2 {

inline constexpr int kSweeps = 2;

// Nominal tilt of sweep m's plane (radians): -pi/6, +pi/6.
inline constexpr double NominalTilt(int sweep) { return sweep == 0 ? -kPi / 6 : kPi / 6; }

// Factory calibration of one sweep, in the firmware's units (radians).
struct SweepCalibration {
  double phase = 0, tilt = 0, curve = 0, gibmag = 0, gibphase = 0, ogeemag = 0, ogeephase = 0;
};
struct StationCalibration {
  SweepCalibration sweep[kSweeps];
};

// Which terms a station's raw angles are modelled with.
enum class Model { kFirmware, kFull };

// The terms RawAngle reads, as a parameter block (phase, tilt, gibmag,
// gibphase, curve, ogeemag, ogeephase): the calibration can estimate them.
inline constexpr int kTerms = 7;
inline void ToTerms(const SweepCalibration& c, double terms[kTerms]) {
  terms[0] = c.phase;
  terms[1] = c.tilt;
  terms[2] = c.gibmag;
  terms[3] = c.gibphase;
  terms[4] = c.curve;
  terms[5] = c.ogeemag;
  terms[6] = c.ogeephase;
}
inline void FromTerms(const double terms[kTerms], SweepCalibration* c) {
  c->phase = terms[0];
  c->tilt = terms[1];
  c->gibmag = terms[2];
  c->gibphase = terms[3];
  c->curve = terms[4];
  c->ogeemag = terms[5];
  c->ogeephase = terms[6];
}

template <typename T>
T Clamp1(const T& u) {
  if (u > T(1.0)) return T(1.0);
  if (u < T(-1.0)) return T(-1.0);
  return u;
}

// The raw angle of sweep `sweep` on the station-frame point (x, y, z), with
// the calibration terms of that sweep (ToTerms order; all zero: the ideal
// angle). kFirmware reads the first four. The asin arguments are clamped to
// [-1, 1] as the firmware does; InReach says whether they needed to be.
template <typename T, typename S>
T RawAngle(const T& x, const T& y, const T& z, int sweep, const S* terms, Model model = Model::kFirmware) {
  using std::asin;
  using std::atan2;
  using std::cos;
  using std::sin;
  using std::sqrt;
  using std::tan;
  const T ax = atan2(y, x);
  const T r = sqrt(x * x + y * y);
  const T gib = terms[2] * cos(ax + terms[3]);
  if (model == Model::kFirmware) return ax + asin(Clamp1(z * tan(S(NominalTilt(sweep)) - terms[1]) / r)) - terms[0] + gib;
  // Y is minus the firmware's (t - tilt): alpha = ax - asin(tan(Y) z / r).
  const S Y = terms[1] - S(NominalTilt(sweep));
  const T a = Clamp1(tan(Y) * z / r);
  const T e = asin(Clamp1(z / (sqrt(x * x + y * y + z * z) * cos(Y))));
  // libsurvive's series in e: m and its companion m'.
  static constexpr double f[6] = {-8.0108022e-06, 0.0028679863, 5.3685255000000001e-06, 0.0076069798000000001, 0, 0};
  T m = T(f[0]), mp = T(0.0);
  for (int i = 0; i < 6; ++i) {
    mp = mp * e + m;
    m = m * e + T(f[i]);
  }
  const T k = terms[4] + terms[5] * sin(ax - asin(a) + terms[6]);
  const T a2 = Clamp1(a + m * k / (cos(Y) - mp * k * sin(Y)));
  return ax - asin(a2) - terms[0] + gib;
}

inline double RawAngle(const Vec3& q, int sweep, const SweepCalibration& c, Model model = Model::kFirmware) {
  double t[kTerms];
  ToTerms(c, t);
  return RawAngle(q.x(), q.y(), q.z(), sweep, t, model);
}
inline double IdealAngle(const Vec3& q, int sweep) {
  const double t[kTerms] = {0, 0, 0, 0, 0, 0, 0};
  return RawAngle(q.x(), q.y(), q.z(), sweep, t);
}

// RawAngle and its gradient with respect to q (the template above
// differentiated by ceres::Jet).
double RawAngleAndGradient(const Vec3& q, int sweep, const SweepCalibration& c, Model model, Eigen::RowVector3d* grad);

// True when both sweeps reach q: in front of the station (x > 0), the asin
// argument of either sweep within [-1, 1] with margin, and within the given
// half field of view about x (azimuth and elevation, radians).
bool InReach(const Vec3& q, double half_fov = 60 * kDeg);

// The direction (1, y, z) in the station frame that an ideal station sees at
// the ideal angles (a0, a1) of sweeps 0 and 1 (the firmware's idealToDistortedV2
// reconstruction: y = tan((a0 + a1) / 2), z = sin(a1 - a0) / (tan(pi/6) (cos a0 + cos a1))).
Vec3 DirectionFromIdeal(double a0, double a1);

// The raw angles the station measures for the ideal angles (a0, a1): the
// firmware's idealToDistortedV2 in double precision.
void IdealToRaw(const StationCalibration& cal, const double ideal[2], double raw[2]);

// The firmware's correction, raw -> ideal, by its fixed-point iteration
// ideal += raw - IdealToRaw(ideal), from ideal = raw. The firmware stops after
// 5 iterations or when both updates are below 0.0005 rad; those are the
// defaults. Returns the iterations done.
int CorrectAngles(const StationCalibration& cal, const double raw[2], double ideal[2], int max_iterations = 5,
                  double tolerance = 5e-4);

}  // namespace lps::lh2
