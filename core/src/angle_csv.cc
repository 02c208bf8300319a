#include <lps/angle_csv.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstdio>
#include <fstream>
#include <map>
#include <ostream>
#include <sstream>

namespace lps {

void WriteAngleHeader(std::ostream& os) { os << "t_ns,transmitter_id,sensor,sweep,angle_rad\n"; }

void WriteAngleRows(std::ostream& os, const AngleRevolution& rev) {
  char buf[96];
  std::vector<AngleHit> hits = rev.hits;
  std::stable_sort(hits.begin(), hits.end(), [](const AngleHit& a, const AngleHit& b) { return a.t < b.t; });
  for (const auto& h : hits) {
    std::snprintf(buf, sizeof buf, "%lld,%d,%d,%d,%.17g\n", static_cast<long long>(std::llround(h.t * 1e9)),
                  rev.transmitter, h.sensor, h.sweep, h.angle);
    os << buf;
  }
}

namespace {

bool ParseInt64(const std::string& s, int64_t* v) {
  if (s.empty()) return false;
  char* end = nullptr;
  errno = 0;
  const long long x = std::strtoll(s.c_str(), &end, 10);
  if (errno || *end) return false;
  *v = x;
  return true;
}

bool ParseDouble(const std::string& s, double* v) {
  if (s.empty()) return false;
  char* end = nullptr;
  const double x = std::strtod(s.c_str(), &end);
  if (*end) return false;
  *v = x;
  return true;
}

}  // namespace

bool ReadAngleCsv(const std::string& path, const SiteConfig& site, std::vector<AngleRevolution>* out,
                  CsvReadStats* stats, const std::function<void(const std::string&)>& on_error, std::string* error) {
  std::ifstream f(path);
  if (!f) {
    if (error) *error = path + ": cannot open";
    return false;
  }
  std::string line;
  if (!std::getline(f, line) || (line != "t_ns,transmitter_id,sensor,sweep,angle_rad" &&
                                 line != "t_ns,transmitter_id,sensor,sweep,angle_rad\r")) {
    if (error) *error = path + ":1: expected the header t_ns,transmitter_id,sensor,sweep,angle_rad";
    return false;
  }
  struct Open {
    AngleRevolution rev;
    double t_first = 0, t_last = -1e300;
    unsigned seen[64] = {};
  };
  std::map<int, Open> open;
  std::vector<AngleRevolution> revs;
  auto close = [&](Open* o) {
    if (o->rev.hits.empty()) return;
    double s = 0;
    for (const auto& h : o->rev.hits) s += h.t;
    o->rev.t = s / static_cast<double>(o->rev.hits.size());
    revs.push_back(std::move(o->rev));
    o->rev = AngleRevolution();
    std::fill(std::begin(o->seen), std::end(o->seen), 0u);
  };
  int ln = 1;
  while (std::getline(f, line)) {
    ++ln;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    ++stats->rows;
    auto bad = [&](const std::string& what) {
      ++stats->skipped;
      on_error(path + ":" + std::to_string(ln) + ": " + what);
    };
    std::vector<std::string> c;
    std::stringstream ss(line);
    std::string x;
    while (std::getline(ss, x, ',')) c.push_back(x);
    if (line.back() == ',') c.push_back("");
    if (c.size() != 5) {
      bad("expected 5 fields (t_ns,transmitter_id,sensor,sweep,angle_rad), got " + std::to_string(c.size()));
      continue;
    }
    int64_t t_ns, tx, sensor, sweep;
    double angle;
    if (!ParseInt64(c[0], &t_ns)) {
      bad("t_ns: expected an integer, got '" + c[0] + "'");
      continue;
    }
    if (!ParseInt64(c[1], &tx) || !site.FindTransmitter(static_cast<int>(tx))) {
      bad("transmitter_id: '" + c[1] + "' is not a transmitter of " + site.path);
      continue;
    }
    if (!ParseInt64(c[2], &sensor) || sensor < 0 || sensor >= 64) {
      bad("sensor: expected 0..63, got '" + c[2] + "'");
      continue;
    }
    if (!ParseInt64(c[3], &sweep) || (sweep != 0 && sweep != 1)) {
      bad("sweep: expected 0 or 1, got '" + c[3] + "'");
      continue;
    }
    if (!ParseDouble(c[4], &angle) || !std::isfinite(angle)) {
      bad("angle_rad: expected a finite number, got '" + c[4] + "'");
      continue;
    }
    const FixedTransmitter* t = site.FindTransmitter(static_cast<int>(tx));
    Open& o = open[t->id];
    const double ts = 1e-9 * static_cast<double>(t_ns);
    if (ts < o.t_last) {
      bad("t_ns goes back in time for transmitter " + std::to_string(t->id));
      continue;
    }
    const unsigned bit = 1u << sweep;
    if (!o.rev.hits.empty() && (ts - o.t_first > 0.75 * t->period_s || (o.seen[sensor] & bit))) close(&o);
    if (o.rev.hits.empty()) {
      o.rev.transmitter = t->id;
      o.t_first = ts;
    }
    o.seen[sensor] |= bit;
    o.t_last = ts;
    AngleHit h;
    h.sensor = static_cast<int>(sensor);
    h.sweep = static_cast<int>(sweep);
    h.angle = angle;
    h.t = ts;
    o.rev.hits.push_back(h);
  }
  for (auto& [id, o] : open) close(&o);
  std::stable_sort(revs.begin(), revs.end(), [](const AngleRevolution& a, const AngleRevolution& b) { return a.t < b.t; });
  out->insert(out->end(), std::make_move_iterator(revs.begin()), std::make_move_iterator(revs.end()));
  return true;
}

}  // namespace lps
