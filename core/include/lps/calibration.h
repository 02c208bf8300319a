// Transmitter calibration and landmark (receiver) map.
#pragma once

#include <lps/types.h>

#include <string>
#include <unordered_map>
#include <vector>

namespace lps {

// A laser plane at the initial rotor position (the strobe instant):
// n . P_b + d = 0, |n| = 1. After the rotor turns by theta it is
// (Rz(theta) n) . P_b + d = 0. The fan is the half-plane (Rz(theta) h) . P_b > 0
// with h = e_z x n (docs/model.md).
struct Plane {
  Vec3 n = Vec3::UnitX();
  double d = 0.0;
};

struct TransmitterCalibration {
  int id = 0;
  double omega = 60.0 * kPi;          // nominal rotor speed, rad/s (anticlockwise about +Z_b)
  double omega_tolerance = 1e-3;      // relative: a measured speed further from nominal is ignored
  Plane planes[2];
  double elevation_min = -60 * kDeg;  // fan elevation limits of a receiver in the body frame:
  double elevation_max = 60 * kDeg;   //   atan2(z_b, hypot(x_b, y_b)) must lie within
  double sigma = 2 * kArcsec;         // hit-angle noise (1 sigma), rad
  double height = kNaN();             // known transmitter height in N (planar solvers); NaN = unknown

  double PeriodSeconds() const { return kTwoPi / omega; }
  static constexpr double kNaN() { return __builtin_nan(""); }
  bool HasHeight() const { return height == height; }
};

struct Landmark {
  int id = 0;
  Vec3 p = Vec3::Zero();  // surveyed coordinates in N, metres
};

class LandmarkMap {
 public:
  // Returns false if the id is already present.
  bool Add(const Landmark& l) {
    if (index_.count(l.id)) return false;
    index_[l.id] = landmarks_.size();
    landmarks_.push_back(l);
    return true;
  }
  const Landmark* Find(int id) const {
    auto it = index_.find(id);
    return it == index_.end() ? nullptr : &landmarks_[it->second];
  }
  const std::vector<Landmark>& all() const { return landmarks_; }
  size_t size() const { return landmarks_.size(); }

 private:
  std::vector<Landmark> landmarks_;
  std::unordered_map<int, size_t> index_;
};

}  // namespace lps
