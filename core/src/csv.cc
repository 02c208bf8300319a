#include <lps/csv.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <ostream>
#include <sstream>

namespace lps {

namespace {

std::vector<std::string> Split(const std::string& line) {
  std::vector<std::string> f;
  std::string cur;
  for (char c : line) {
    if (c == ',') {
      f.push_back(cur);
      cur.clear();
    } else if (c != '\r') {
      cur += c;
    }
  }
  f.push_back(cur);
  return f;
}

bool ParseI64(const std::string& s, int64_t* v) {
  if (s.empty()) return false;
  char* end;
  errno = 0;
  const long long x = std::strtoll(s.c_str(), &end, 10);
  if (*end || errno == ERANGE) return false;
  *v = x;
  return true;
}

bool ParseF(const std::string& s, double* v) {
  if (s.empty()) return false;
  char* end;
  const double x = std::strtod(s.c_str(), &end);
  if (*end || !std::isfinite(x)) return false;
  *v = x;
  return true;
}

// Largest hub time accepted, ns (the year 2096; the node's validator uses
// the same bound, lps_node/validator.h).
constexpr int64_t kMaxTimeNs = kMaxHubTimeNs;

const char* kTimingHeader = "transmitter_id,sweep,receiver_id,t0_ns,t1_ns,t2_ns";
const char* kTruthHeader = "transmitter_id,sweep,x,y,z,qw,qx,qy,qz";
const char* kRateHeader = "t_ns,wx,wy,wz";

}  // namespace

bool ReadTimingCsv(const std::string& path, std::vector<TimedRevolution>* out, CsvReadStats* stats,
                   const std::function<void(const std::string&)>& on_error, std::string* error) {
  std::ifstream f(path);
  if (!f) {
    *error = path + ": cannot open timing file";
    return false;
  }
  std::string line;
  if (!std::getline(f, line) || Split(line) != Split(kTimingHeader)) {
    *error = path + ":1: expected header '" + kTimingHeader + "'";
    return false;
  }
  std::map<std::pair<int, int64_t>, size_t> index;
  static const char* names[] = {"transmitter_id", "sweep", "receiver_id", "t0_ns", "t1_ns", "t2_ns"};
  int lineno = 1;
  while (std::getline(f, line)) {
    ++lineno;
    if (line.empty() || line == "\r") continue;
    ++stats->rows;
    const auto fields = Split(line);
    std::string what;
    int64_t v[6] = {};
    if (fields.size() != 6) {
      what = "expected 6 fields, got " + std::to_string(fields.size());
    } else {
      for (int i = 0; i < 6 && what.empty(); ++i)
        if (!ParseI64(fields[i], &v[i])) what = std::string(names[i]) + " '" + fields[i] + "' is not an integer";
      if (what.empty() && (v[0] < 0 || v[0] > 2147483647)) what = "transmitter_id out of range";
      if (what.empty() && (v[2] < 0 || v[2] > 2147483647)) what = "receiver_id out of range";
      // Hub times in [0, kMaxTimeNs]: any int64 would let t1 - t0 (and the
      // solvers' t0 - origin) overflow (found by bench/fuzz).
      for (int i = 3; i < 6 && what.empty(); ++i)
        if (v[i] < 0 || v[i] > kMaxTimeNs)
          what = std::string(names[i]) + " " + fields[i] + " out of range [0, 4e18]";
    }
    if (!what.empty()) {
      ++stats->skipped;
      if (on_error) on_error(path + ":" + std::to_string(lineno) + ": " + what + "; row skipped");
      continue;
    }
    const auto key = std::make_pair(static_cast<int>(v[0]), v[1]);
    auto it = index.find(key);
    if (it == index.end()) {
      it = index.emplace(key, out->size()).first;
      TimedRevolution r;
      r.transmitter_id = key.first;
      r.sweep = key.second;
      r.first_line = lineno;
      out->push_back(r);
    }
    (*out)[it->second].hits.push_back({static_cast<int>(v[2]), v[3], v[4], v[5]});
  }
  return true;
}

bool ReadTruthCsv(const std::string& path, std::map<std::pair<int, int64_t>, Pose>* out, CsvReadStats* stats,
                  const std::function<void(const std::string&)>& on_error, std::string* error) {
  std::ifstream f(path);
  if (!f) {
    *error = path + ": cannot open truth file";
    return false;
  }
  std::string line;
  if (!std::getline(f, line) || Split(line) != Split(kTruthHeader)) {
    *error = path + ":1: expected header '" + kTruthHeader + "'";
    return false;
  }
  int lineno = 1;
  while (std::getline(f, line)) {
    ++lineno;
    if (line.empty()) continue;
    ++stats->rows;
    const auto fl = Split(line);
    int64_t id, sweep;
    double d[7];
    bool ok = fl.size() == 9 && ParseI64(fl[0], &id) && ParseI64(fl[1], &sweep);
    for (int i = 0; ok && i < 7; ++i) ok = ParseF(fl[2 + i], &d[i]);
    if (!ok) {
      ++stats->skipped;
      if (on_error) on_error(path + ":" + std::to_string(lineno) + ": malformed truth row; skipped");
      continue;
    }
    (*out)[{static_cast<int>(id), sweep}] =
        Pose::FromQuaternion(Eigen::Quaterniond(d[3], d[4], d[5], d[6]), Vec3(d[0], d[1], d[2]));
  }
  return true;
}

bool ReadRateCsv(const std::string& path, std::vector<TimedRate>* out, CsvReadStats* stats,
                 const std::function<void(const std::string&)>& on_error, std::string* error) {
  std::ifstream f(path);
  if (!f) {
    *error = path + ": cannot open gyro file";
    return false;
  }
  std::string line;
  if (!std::getline(f, line) || Split(line) != Split(kRateHeader)) {
    *error = path + ":1: expected header '" + kRateHeader + "'";
    return false;
  }
  int lineno = 1;
  auto skip = [&](const std::string& what) {
    ++stats->skipped;
    if (on_error) on_error(path + ":" + std::to_string(lineno) + ": " + what + "; skipped");
  };
  while (std::getline(f, line)) {
    ++lineno;
    if (line.empty()) continue;
    ++stats->rows;
    const auto fl = Split(line);
    TimedRate r;
    bool ok = fl.size() == 4 && ParseI64(fl[0], &r.t_ns);
    for (int i = 0; ok && i < 3; ++i) ok = ParseF(fl[1 + i], &r.w[i]);
    if (!ok) {
      skip("malformed gyro row (expected t_ns,wx,wy,wz)");
      continue;
    }
    if (std::string why; !lps::CheckRateSample(r, &why)) {
      skip(why);
      continue;
    }
    if (!out->empty() && r.t_ns <= out->back().t_ns) {
      skip("t_ns " + fl[0] + " not after the previous row's");
      continue;
    }
    out->push_back(r);
  }
  return true;
}

void WriteRateHeader(std::ostream& os) { os << kRateHeader << '\n'; }

void WriteRateRow(std::ostream& os, const TimedRate& r) {
  char buf[160];
  std::snprintf(buf, sizeof buf, "%lld,%.9g,%.9g,%.9g\n", static_cast<long long>(r.t_ns), r.w.x(), r.w.y(), r.w.z());
  os << buf;
}

void WriteTimingHeader(std::ostream& os) { os << kTimingHeader << '\n'; }

void WriteTimingRows(std::ostream& os, const SimRevolution& rev) {
  for (const auto& h : rev.hits)
    os << rev.transmitter_id << ',' << rev.sweep << ',' << h.receiver_id << ',' << h.t0 << ',' << h.t1 << ',' << h.t2
       << '\n';
}

void WriteTruthHeader(std::ostream& os) { os << kTruthHeader << '\n'; }

void WriteTruthRow(std::ostream& os, int id, int64_t sweep, const Pose& p) {
  const auto q = p.Quaternion();
  char buf[256];
  std::snprintf(buf, sizeof buf, "%d,%lld,%.9f,%.9f,%.9f,%.12f,%.12f,%.12f,%.12f\n", id, static_cast<long long>(sweep),
                p.T.x(), p.T.y(), p.T.z(), q.w(), q.x(), q.y(), q.z());
  os << buf;
}

void WritePoseHeader(std::ostream& os) {
  os << "transmitter_id,sweep,status,solver,x,y,z,qw,qx,qy,qz,yaw_deg,pitch_deg,roll_deg,rms_residual_rad,"
        "receivers_used,solve_ns";
  for (int i = 0; i < 36; ++i) os << ",cov_" << i;
  os << ",hits_rejected\n";  // appended last: the columns before it keep their places
}

void WritePoseRow(std::ostream& os, int id, int64_t sweep, const SolveResult& r, const std::string& solver) {
  os << id << ',' << sweep << ',' << ToString(r.status) << ',' << solver;
  if (!HasPose(r.status)) {
    for (int i = 0; i < 13 + 36; ++i) os << ',';
    os << ',' << r.hits_rejected << '\n';
    return;
  }
  const auto q = r.pose.Quaternion();
  const auto e = ToEuler(r.pose.C);
  char buf[512];
  std::snprintf(buf, sizeof buf, ",%.9f,%.9f,%.9f,%.12f,%.12f,%.12f,%.12f,%.9f,%.9f,%.9f,%.6e,%d,%lld", r.pose.T.x(),
                r.pose.T.y(), r.pose.T.z(), q.w(), q.x(), q.y(), q.z(), e.yaw / kDeg, e.pitch / kDeg, e.roll / kDeg,
                r.rms_residual_rad, r.receivers_used, static_cast<long long>(r.solve_ns));
  os << buf;
  for (int i = 0; i < 36; ++i) {
    if (r.has_covariance) {
      std::snprintf(buf, sizeof buf, ",%.6e", r.covariance(i / 6, i % 6));
      os << buf;
    } else {
      os << ',';
    }
  }
  os << ',' << r.hits_rejected << '\n';
}

}  // namespace lps
