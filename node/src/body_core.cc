#include <lps_node/body_core.h>

#include <spdlog/spdlog.h>

#include <cmath>
#include <sstream>

namespace lps::node {

const char* AnglesRejectName(AnglesReject r) {
  switch (r) {
    case AnglesReject::kUnknownBody: return "unknown_body";
    case AnglesReject::kUnknownTransmitter: return "unknown_transmitter";
    case AnglesReject::kSensorOutsideBody: return "sensor_outside_body";
    case AnglesReject::kBadSweep: return "bad_sweep";
    case AnglesReject::kNonFiniteAngle: return "non_finite_angle";
    case AnglesReject::kTooManyHits: return "too_many_hits";
    case AnglesReject::kNoHits: return "no_hits";
    case AnglesReject::kTimeBackwards: return "time_backwards";
    case AnglesReject::kCount: break;
  }
  return "?";
}

BodyCore::BodyCore(SiteConfig site, int max_hits, std::string topic)
    : site_(std::move(site)), max_hits_(max_hits), topic_(std::move(topic)) {
  slots_.reserve(site_.bodies.size());
  for (const Body& b : site_.bodies) {
    Slot s;
    s.body = &b;
    s.tracker = std::make_unique<BodyTracker>(site_, b);
    s.rev.hits.reserve(static_cast<size_t>(max_hits_));
    s.out.body_id = b.id;
    s.out.message.reserve(256);
    slots_.push_back(std::move(s));
  }
}

BodyCore::Slot* BodyCore::Find(int body_id) {
  for (Slot& s : slots_)
    if (s.body->id == body_id) return &s;
  return nullptr;
}

uint64_t BodyCore::rejected() const {
  uint64_t n = 0;
  for (const auto& r : rejected_) n += r.load(std::memory_order_relaxed);
  return n;
}

const BodyPoseOut* BodyCore::Reject(Slot* slot, const AnglesSample& s, AnglesReject r, const std::string& what) {
  const auto k = static_cast<size_t>(r);
  rejected_[k].fetch_add(1, std::memory_order_relaxed);
  const std::string where = topic_ + ": body " + std::to_string(s.body_id) + " transmitter " +
                            std::to_string(s.transmitter_id) + " revolution " + std::to_string(s.revolution);
  if (!logged_[k]) {
    logged_[k] = true;
    spdlog::warn("{}: sample rejected ({}): {} (logged once; every such sample is counted as {})", where,
                 AnglesRejectName(r), what, AnglesRejectName(r));
  }
  if (!slot) return nullptr;
  BodyPoseOut& o = slot->out;
  o.transmitter_id = s.transmitter_id;
  o.revolution = s.revolution;
  o.t_ns = 0;
  o.last_hit_ns = 0;
  o.source_stamp_ns = s.source_stamp_ns;
  o.taken_ns = s.taken_ns;
  o.status = SolveStatus::INVALID_INPUT;
  o.message.assign(AnglesRejectName(r));
  o.message.append(": ");
  o.message.append(what, 0, 240);
  o.has_pose = false;
  o.pose = Pose();
  o.v.setZero();
  o.w.setZero();
  o.cov.setZero();
  o.hits_used = 0;
  o.hits_rejected = static_cast<int>(s.hits.size());
  poses_out_.fetch_add(1, std::memory_order_relaxed);
  return &o;
}

const BodyPoseOut* BodyCore::Process(const AnglesSample& s) {
  samples_in_.fetch_add(1, std::memory_order_relaxed);
  Slot* slot = Find(s.body_id);
  if (!slot) {
    last_unknown_body_.store(s.body_id, std::memory_order_relaxed);
    std::string known;
    for (const Body& b : site_.bodies) known += (known.empty() ? "" : ", ") + std::to_string(b.id);
    return Reject(nullptr, s, AnglesReject::kUnknownBody,
                  "the site has no body " + std::to_string(s.body_id) + " (bodies: " + known + ")");
  }
  if (!site_.FindTransmitter(s.transmitter_id))
    return Reject(slot, s, AnglesReject::kUnknownTransmitter,
                  "the site has no transmitter " + std::to_string(s.transmitter_id));
  if (s.hits.empty()) return Reject(slot, s, AnglesReject::kNoHits, "the sample has no hits");
  if (static_cast<int>(s.hits.size()) > max_hits_)
    return Reject(slot, s, AnglesReject::kTooManyHits,
                  std::to_string(s.hits.size()) + " hits, node.max_hits is " + std::to_string(max_hits_));
  const int sensors = static_cast<int>(slot->body->sensors.size());
  for (size_t i = 0; i < s.hits.size(); ++i) {
    const AnglesHitIn& h = s.hits[i];
    if (h.sensor < 0 || h.sensor >= sensors)
      return Reject(slot, s, AnglesReject::kSensorOutsideBody,
                    "hit " + std::to_string(i) + ": sensor " + std::to_string(h.sensor) + " outside the body's " +
                        std::to_string(sensors) + " sensors (" + slot->body->name + ")");
    if (h.sweep != 0 && h.sweep != 1)
      return Reject(slot, s, AnglesReject::kBadSweep,
                    "hit " + std::to_string(i) + ": sweep " + std::to_string(h.sweep) + " is not 0 or 1");
    if (!std::isfinite(h.angle_rad))
      return Reject(slot, s, AnglesReject::kNonFiniteAngle, "hit " + std::to_string(i) + ": angle is not finite");
  }
  // The revolution as the offline reader builds it (lps/lh2_input.h): each
  // hit at its own instant, the revolution at their mean, summed in order.
  AngleRevolution& rev = slot->rev;
  rev.transmitter = s.transmitter_id;
  rev.hits.clear();
  double tsum = 0;
  int64_t last_ns = s.hits[0].t_ns;
  for (const AnglesHitIn& h : s.hits) {
    AngleHit a;
    a.sensor = h.sensor;
    a.sweep = h.sweep;
    a.angle = h.angle_rad;
    a.t = static_cast<double>(h.t_ns) * 1e-9;
    tsum += a.t;
    if (h.t_ns > last_ns) last_ns = h.t_ns;
    rev.hits.push_back(a);
  }
  rev.t = tsum / static_cast<double>(rev.hits.size());
  if (slot->have_t && rev.t < slot->last_t)
    return Reject(slot, s, AnglesReject::kTimeBackwards,
                  "its instant " + std::to_string(rev.t) + " s is before the body's previous revolution at " +
                      std::to_string(slot->last_t) + " s");
  slot->have_t = true;
  slot->last_t = rev.t;

  const BodyEstimate e = slot->tracker->AddRevolution(rev);
  BodyPoseOut& o = slot->out;
  o.transmitter_id = s.transmitter_id;
  o.revolution = s.revolution;
  o.t_ns = std::llround(rev.t * 1e9);
  o.last_hit_ns = last_ns;
  o.source_stamp_ns = s.source_stamp_ns;
  o.taken_ns = s.taken_ns;
  o.status = e.status;
  o.message.assign(e.message, 0, 256);
  o.has_pose = e.has_pose;
  o.pose = e.has_pose ? e.pose : Pose();
  o.v = e.has_pose ? e.v : Vec3::Zero();
  o.w = e.has_pose ? e.w : Vec3::Zero();
  if (e.has_pose) o.cov = e.cov;
  else o.cov.setZero();
  o.hits_used = e.hits_used;
  o.hits_rejected = e.hits_rejected;
  poses_out_.fetch_add(1, std::memory_order_relaxed);
  if (e.status == SolveStatus::OK) poses_ok_.fetch_add(1, std::memory_order_relaxed);
  return &o;
}

std::string BodyCore::Summary() const {
  std::ostringstream os;
  os << samples_in() << " angle samples, " << poses_out() << " body poses (" << poses_ok() << " OK), " << rejected()
     << " rejected";
  for (int k = 0; k < kAnglesRejectKinds; ++k) {
    const uint64_t n = rejected(static_cast<AnglesReject>(k));
    if (n) os << ", " << AnglesRejectName(static_cast<AnglesReject>(k)) << " " << n;
  }
  return os.str();
}

}  // namespace lps::node
