// The node's body mode without DDS (docs/bodies.md "In the node"): a site
// of fixed transmitters, one BodyTracker per configured body, and the
// checks every Angles sample passes before it reaches a tracker.
//
// Each sample is one revolution of one transmitter on one body. A valid one
// becomes an AngleRevolution (hit instants t_ns * 1e-9 s, the revolution's
// instant their mean, as lps::Lh2InputFromLog builds it) and goes to its
// body's tracker; the estimate is the pose to publish, OK or not. An
// invalid one is counted by kind, logged the first time its kind occurs,
// and never reaches a tracker: it gives an INVALID_INPUT pose of its body
// naming what was wrong, or, for a body the site does not have, no pose at
// all (no instance is created for an id nobody configured).
//
// No IMU input: the trackers run on the angles alone (their motion model
// without an accelerometer), whatever the site says of the body's IMU.
//
// Process is called from one thread at a time (the DDS reader's listener);
// the counters may be read from any thread. No allocation per sample once
// each body has had its first revolutions.
#pragma once

#include <lps/body_tracker.h>
#include <lps/site.h>
#include <lps/status.h>
#include <lps/types.h>

#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace lps::node {

// One Angles sample (idl/lps.idl), DDS-free.
struct AnglesHitIn {
  int sensor = 0;
  int sweep = 0;
  double angle_rad = 0;
  int64_t t_ns = 0;  // receiver clock
};
struct AnglesSample {
  int body_id = 0;
  int transmitter_id = 0;
  int64_t revolution = 0;
  int64_t source_stamp_ns = 0;
  int64_t taken_ns = 0;  // host time the DDS listener took it (0 = not through DDS)
  std::vector<AnglesHitIn> hits;
};

// One BodyPose to publish.
struct BodyPoseOut {
  int body_id = 0;
  int transmitter_id = 0;
  int64_t revolution = 0;
  int64_t t_ns = 0;  // the revolution's instant (mean hit instant), receiver clock; 0 when rejected without hits
  int64_t last_hit_ns = 0;  // the latest hit instant, receiver clock (maps t_ns to the host clock)
  int64_t source_stamp_ns = 0;
  int64_t taken_ns = 0;
  SolveStatus status = SolveStatus::INVALID_INPUT;
  std::string message;
  bool has_pose = false;  // a track runs: pose, twist and covariance are its state
  Pose pose;
  Vec3 v = Vec3::Zero(), w = Vec3::Zero();
  Mat6 cov = Mat6::Zero();
  int hits_used = 0;
  int hits_rejected = 0;
};

// Why a sample was rejected before its tracker.
enum class AnglesReject {
  kUnknownBody,         // body_id not in the site (no pose)
  kUnknownTransmitter,  // transmitter_id not in the site
  kSensorOutsideBody,   // a hit's sensor index outside the body's sensors
  kBadSweep,            // a hit's sweep not 0 or 1
  kNonFiniteAngle,      // a hit's angle NaN or infinite
  kTooManyHits,         // more hits than node.max_hits
  kNoHits,              // an empty sample
  kTimeBackwards,       // the revolution's instant before the body's previous one
  kCount
};
constexpr int kAnglesRejectKinds = static_cast<int>(AnglesReject::kCount);
const char* AnglesRejectName(AnglesReject r);  // "unknown_body", ...

class BodyCore {
 public:
  // max_hits: node.max_hits. topic: named in the log lines ("lps/angles").
  BodyCore(SiteConfig site, int max_hits, std::string topic);
  BodyCore(const BodyCore&) = delete;  // the trackers point at site_
  BodyCore& operator=(const BodyCore&) = delete;

  // The pose to publish for this sample (valid until the next call), or
  // nullptr when there is none (an unknown body).
  const BodyPoseOut* Process(const AnglesSample& s);

  const SiteConfig& site() const { return site_; }
  uint64_t samples_in() const { return samples_in_.load(std::memory_order_relaxed); }
  uint64_t poses_out() const { return poses_out_.load(std::memory_order_relaxed); }
  uint64_t poses_ok() const { return poses_ok_.load(std::memory_order_relaxed); }
  uint64_t rejected() const;  // all kinds
  uint64_t rejected(AnglesReject r) const {
    return rejected_[static_cast<size_t>(r)].load(std::memory_order_relaxed);
  }
  int last_unknown_body() const { return last_unknown_body_.load(std::memory_order_relaxed); }
  // One line of every counter (lps_node logs it at exit).
  std::string Summary() const;

 private:
  struct Slot {
    const Body* body = nullptr;
    std::unique_ptr<BodyTracker> tracker;
    AngleRevolution rev;  // scratch, reserved
    BodyPoseOut out;
    bool have_t = false;
    double last_t = 0;
  };
  Slot* Find(int body_id);
  // Counts r, logs it the first time, and fills the slot's INVALID_INPUT pose.
  const BodyPoseOut* Reject(Slot* slot, const AnglesSample& s, AnglesReject r, const std::string& what);

  const SiteConfig site_;
  const int max_hits_;
  const std::string topic_;
  std::vector<Slot> slots_;  // one per configured body, configuration order
  std::atomic<uint64_t> samples_in_{0}, poses_out_{0}, poses_ok_{0};
  std::array<std::atomic<uint64_t>, kAnglesRejectKinds> rejected_{};
  std::array<bool, kAnglesRejectKinds> logged_{};
  std::atomic<int> last_unknown_body_{-1};
};

}  // namespace lps::node
