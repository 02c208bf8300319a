#include <lps/body_pose_csv.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <ostream>
#include <sstream>

namespace lps {

void WriteBodyPoseHeader(std::ostream& os) {
  os << "t_ns,body_id,transmitter_id,status,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz,hits_used,hits_rejected,position_sigma_mm";
  for (int i = 0; i < 36; ++i) os << ",cov_" << i;
  os << "\n";
}

void WriteBodyPoseRow(std::ostream& os, int body_id, const BodyEstimate& e) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%lld", static_cast<long long>(std::llround(e.t * 1e9)));
  os << buf << "," << body_id << "," << e.transmitter << "," << ToString(e.status);
  if (!e.has_pose) {
    for (int i = 0; i < 13; ++i) os << ",";
    os << "," << e.hits_used << "," << e.hits_rejected << ",";
    for (int i = 0; i < 36; ++i) os << ",";
    os << "\n";
    return;
  }
  const Eigen::Quaterniond q = e.pose.Quaternion();
  auto num = [&](double v) {
    std::snprintf(buf, sizeof buf, ",%.9g", v);
    os << buf;
  };
  for (int k = 0; k < 3; ++k) num(e.pose.T[k]);
  num(q.w());
  num(q.x());
  num(q.y());
  num(q.z());
  for (int k = 0; k < 3; ++k) num(e.v[k]);
  for (int k = 0; k < 3; ++k) num(e.w[k]);
  os << "," << e.hits_used << "," << e.hits_rejected;
  num(1e3 * e.position_sigma_m);
  for (int i = 0; i < 36; ++i) num(e.cov(i / 6, i % 6));
  os << "\n";
}

bool ReadBodyPoseCsv(const std::string& path, std::vector<BodyPoseRow>* out, int* skipped,
                     const std::function<void(const std::string&)>& on_error, std::string* error) {
  std::ifstream f(path);
  if (!f) {
    if (error) *error = path + ": cannot open";
    return false;
  }
  std::string line;
  std::getline(f, line);
  std::ostringstream h;
  WriteBodyPoseHeader(h);
  if (line + "\n" != h.str()) {
    if (error) *error = path + ":1: not a body pose CSV header";
    return false;
  }
  int ln = 1;
  *skipped = 0;
  while (std::getline(f, line)) {
    ++ln;
    std::vector<std::string> cols;
    std::stringstream ss(line);
    std::string c;
    while (std::getline(ss, c, ',')) cols.push_back(c);
    if (!line.empty() && line.back() == ',') cols.push_back("");
    auto bad = [&](const std::string& what) {
      ++*skipped;
      on_error(path + ":" + std::to_string(ln) + ": " + what);
    };
    if (cols.size() != 56) {
      bad("expected 56 fields, got " + std::to_string(cols.size()));
      continue;
    }
    BodyPoseRow r;
    try {
      size_t used = 0;
      r.t_ns = std::stoll(cols[0], &used);
      r.body_id = std::stoi(cols[1]);
      r.e.transmitter = std::stoi(cols[2]);
      if (!FromString(cols[3], &r.e.status)) {
        bad("unknown status '" + cols[3] + "'");
        continue;
      }
      r.e.t = 1e-9 * static_cast<double>(r.t_ns);
      r.has_pose = !cols[4].empty();
      r.e.has_pose = r.has_pose;
      if (r.has_pose) {
        double v[13];
        for (int k = 0; k < 13; ++k) v[k] = std::stod(cols[4 + k]);
        r.e.pose = Pose::FromQuaternion(Eigen::Quaterniond(v[3], v[4], v[5], v[6]), Vec3(v[0], v[1], v[2]));
        r.e.v = Vec3(v[7], v[8], v[9]);
        r.e.w = Vec3(v[10], v[11], v[12]);
        r.e.position_sigma_m = 1e-3 * std::stod(cols[19]);
        for (int i = 0; i < 36; ++i) r.e.cov(i / 6, i % 6) = std::stod(cols[20 + i]);
      }
      r.e.hits_used = std::stoi(cols[17]);
      r.e.hits_rejected = std::stoi(cols[18]);
    } catch (const std::exception&) {
      bad("a field is not a number");
      continue;
    }
    out->push_back(r);
  }
  return true;
}

}  // namespace lps
