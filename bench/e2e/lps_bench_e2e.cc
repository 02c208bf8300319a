// lps_bench_e2e: end-to-end latency of the pose service, separate processes
// over loopback (bench/README.md).
//
// The driver (this process) spawns the target — lps_node, or the pass-through
// baseline lps_bench_echo — publishes <prefix>timing samples (idl/lps.idl) at
// the sweep rate for 1..N transmitters and subscribes to <prefix>pose.
// Latency = pose received - timing written, matched by (transmitter, sweep),
// both instants taken in this process on CLOCK_MONOTONIC (the node's own
// stamps are not used). The transmitters' sweeps are spread evenly over the
// period (independent strobe phases).
//
// Timings: lps::Simulator on the reference calibration and landmarks
// (config/lps.yaml), one lps::CircleWeave per transmitter (phase 2 pi i / N),
// sigma 2 arcsec, rotor speed = the publishing rate; each hit at the pose of
// its own instant (--frozen: pose frozen over each revolution, which the
// node's tracking twist then contradicts).
// The node gets a generated configuration: the base file's first transmitter
// replicated as ids 1..N with rev_per_s = rate (optionally --chain), and
// node.qos_file / domain_id / log_level set.
//
// Per case: published, received, lost, late (latency > one period), deadline
// misses (each whole 100 ms, kPoseDeadlineNs, between two consecutive poses
// of a transmitter received here, or before its first; counted by the driver,
// as a DDS reader requesting a 100 ms deadline would, without the DDS timer
// that costs latency on every sample: bench/README.md),
// latency p50/p90/p99/p99.9/max (us), and the target's CPU% from
// /proc/<pid>/stat over the measured window.
//
//   lps_bench_e2e --case echo:1:30:30 --case node:1:30:30 --out e2e.json --md e2e.md
//   lps_bench_e2e --search node:5           # highest 1-transmitter rate, no loss, <= 1 % late
//   lps_bench_e2e --security PKI --case node:1:30:30 --case node+sec:1:30:30   # DDS Security's cost
//     (PKI: a scripts/make_demo_pki.sh directory; +sec: the node with the node identity, the driver with the
//     bench identity; bench/e2e/SECURITY.md)
#include "child_process.h"
#include "e2e_dds.h"

#include <lps/config.h>
#include <lps/simulator.h>
#include <lps_node/security_options.h>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <yaml-cpp/yaml.h>

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <regex>
#include <sstream>
#include <thread>
#include <map>
#include <mutex>
#include <vector>

namespace {

using namespace lps::bench;
using json = nlohmann::json;

struct Options {
  std::vector<std::string> cases, searches;
  std::string qos, recv = "listener", config, chain, out, md, logdir = ".", node_exe, echo_exe, prefix = "lps/";
  std::string dispatch;  // node.dispatch override ("" = the configuration's)
  std::string estimator;  // tracking.estimator override: tracker | chain ("" = the configuration's)
  double prewarm = -1;   // node.prewarm_lead_s override (< 0 = the configuration's)
  int queue_depth = 0;   // node.queue_depth override (0 = the configuration's)
  std::string label;
  std::string security;  // a make_demo_pki.sh directory, for the +sec cases
  int domain = 77;
  int shards = 1;  // node target: this many lps_node processes, each serving a contiguous range of the ids (node.shard)
  bool moving = true, echo_waitset = false;
  double warmup_s = 1.0, drain_s = 1.0;
};

struct Spec {
  std::string target;  // node | echo
  std::string chain;   // node: chain override "a>b" ("" = --chain or the configuration's)
  int ntx = 1;
  double rate = 30;
  double duration = 10;
  bool secure = false;  // DDS Security on for the driver and the node (--security)
  std::string Name() const {
    std::ostringstream s;
    s << target << (chain.empty() ? "" : "/" + chain) << (secure ? "+sec" : "") << " " << ntx << "tx@" << rate << "Hz " << duration << "s";
    return s.str();
  }
};

struct Result {
  Spec spec;
  bool ok = false;
  std::string error;
  uint64_t published = 0, received = 0, lost = 0, late = 0, deadline_missed = 0, driver_late = 0;
  // Per transmitter (an honest driver): revolutions published in
  // the measured window and never answered, summed and worst; the
  // transmitters that got no pose at all (their ids, the first 20).
  uint64_t unanswered = 0, unanswered_worst = 0, silent_transmitters = 0;
  std::vector<int> silent_ids;
  // The loss ledger over the whole run (warm-up included), from the driver's
  // counts and the nodes' final Health (node target only; have_ledger false
  // when no fresh Health came). Three legs, each "actual" from counts of
  // samples on both sides and "counted" from the loss counters of the side
  // that saw it: driver -> node (published - node samples_in; counted: node
  // samples_lost_in_dds + samples_rejected_in_dds), inside the node
  // (samples_in - poses_out; counted: dropped_stale + dropped_over_rate +
  // rejected_unknown_transmitter), node -> driver (poses_out - answered;
  // counted: pose_writes_failed + the driver reader's sample-lost count).
  // silent = what no counter saw: sum over legs of max(0, actual - counted).
  bool have_ledger = false;
  uint64_t published_all = 0, answered_all = 0, node_samples_in = 0, node_poses_out = 0;
  uint64_t lost_to_node = 0, counted_to_node = 0, lost_in_node = 0, counted_in_node = 0, lost_to_driver = 0,
           counted_to_driver = 0, node_sweeps_missed = 0, silent_loss = 0;
  // Per transmitter, from the Health pages: those whose samples_in +
  // sweeps_missed differs from what was published to them, and the sum of
  // the shortfalls (losses no sweep gap revealed).
  uint64_t tx_gap_mismatch = 0, tx_gap_shortfall = 0, tx_sweeps_backwards = 0, tx_sweep_jumps = 0;
  uint64_t status_ok = 0, status_flagged = 0, status_failed = 0;
  // Shards: poses received twice for one (transmitter, sweep),
  // and an order-independent digest of the measured poses (transmitter,
  // sweep, status, position bits), equal between two runs that delivered
  // exactly the same poses; per shard process CPU %.
  uint64_t duplicates = 0;
  uint64_t digest = 0;
  int shards = 1;
  std::vector<double> shard_cpu_pct;
  std::string chain;
  double p50 = 0, p90 = 0, p99 = 0, p999 = 0, max = 0, mean = 0, cpu_pct = 0;
  // Split of each latency by the target's own publish stamp (Pose::stamp_ns,
  // CLOCK_REALTIME of the same host): in = timing written -> target publishes
  // (DDS in + the target's work), out = target publishes -> pose received;
  // solve = the node's Pose::solve_ns (0 for the echo). Medians and p99, µs.
  double in_p50 = 0, in_p99 = 0, out_p50 = 0, out_p99 = 0, solve_p50 = 0, solve_p99 = 0;
  // lps_node's own split, from the line it logs at exit
  // (DdsNode::LatencySummary, over its last <= 4096 solved poses, warm-up
  // included): inside = timing taken from DDS -> pose stamped; before = the
  // timing's source stamp -> taken (the hop into the node). -1 = not logged
  // (the echo, or an older node).
  double inside_p50 = -1, inside_p99 = -1, before_p50 = -1, before_p99 = -1;
  // The latency distribution for plots (lps_bench_plot): sorted latencies in
  // µs, every sample of the slowest 1 %, the rest thinned evenly by rank to
  // at most ~1000 points; each with its rank fraction (0..1].
  std::vector<std::pair<double, double>> dist;
};

// ---- process control
// The latency line lps_node logs at exit (DdsNode::LatencySummary):
// "... inside the node (timing taken -> pose written) p50 A p90 B p99 C max D us;
// source stamp -> taken (same-host clocks only) p50 E p90 F p99 G max H us".
void ParseNodeLatency(const std::string& log, Result* r) {
  std::ifstream f(log);
  std::string line;
  const std::regex re(R"(inside the node \(timing taken -> pose written\) p50 ([0-9.]+) p90 [0-9.]+ p99 ([0-9.]+))"
                      R"((?:.*source stamp -> taken \(same-host clocks only\) p50 ([0-9.]+) p90 [0-9.]+ p99 ([0-9.]+))?)");
  std::smatch m;
  while (std::getline(f, line)) {
    if (!std::regex_search(line, m, re)) continue;
    r->inside_p50 = std::stod(m[1]);
    r->inside_p99 = std::stod(m[2]);
    if (m[3].matched) {
      r->before_p50 = std::stod(m[3]);
      r->before_p99 = std::stod(m[4]);
    }
  }
}

using lps::bench::Alive;
using lps::bench::Spawn;
void Stop(pid_t pid) { lps::bench::Stop(pid, 5); }

// utime + stime in seconds.
double CpuSeconds(pid_t pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/stat");
  std::string s((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  const size_t p = s.rfind(')');
  if (p == std::string::npos) return 0;
  std::istringstream in(s.substr(p + 2));
  std::string tok;
  double ut = 0, st = 0;
  for (int field = 3; in >> tok; ++field) {  // field 3 = state
    if (field == 14) ut = std::stod(tok);
    if (field == 15) {
      st = std::stod(tok);
      break;
    }
  }
  return (ut + st) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

std::string CpuModel() {
  std::ifstream f("/proc/cpuinfo");
  std::string line, model;
  int n = 0;
  while (std::getline(f, line)) {
    if (line.rfind("model name", 0) == 0 && model.empty()) model = line.substr(line.find(':') + 2);
    if (line.rfind("processor", 0) == 0) ++n;
  }
  return model + " x" + std::to_string(n);
}

std::string Abs(const std::string& p) {
  if (p.empty() || p[0] == '/') return p;
  char buf[4096];
  return std::string(getcwd(buf, sizeof buf) ? buf : ".") + "/" + p;
}

// ---- timings
struct TxTrack {
  std::vector<std::vector<lps::msg::Hit>> revs;  // hits relative to t0 = 0
};

std::vector<TxTrack> Simulate(const lps::Config& cfg, int ntx, double rate, bool moving) {
  std::vector<TxTrack> out(ntx);
  constexpr int kRevs = 240;
  for (int i = 0; i < ntx; ++i) {
    lps::TransmitterCalibration cal = cfg.transmitters.at(0).calib;
    cal.id = i + 1;
    cal.omega = lps::kTwoPi * rate;
    lps::SimOptions so;
    so.sigma = 2 * lps::kArcsec;
    so.freeze_pose = !moving;
    so.seed = 100 + i;
    so.start_ns = 0;
    lps::Simulator sim(cal, cfg.landmarks, so);
    lps::CircleWeave traj;
    traj.phase = lps::kTwoPi * i / ntx;
    for (const auto& r : sim.Run(traj, kRevs)) {
      std::vector<lps::msg::Hit> hits;
      for (const auto& h : r.hits) {
        lps::msg::Hit m;
        m.receiver_id(h.receiver_id);
        m.t0(0);
        m.t1(h.t1 - h.t0);
        m.t2(h.t2 - h.t0);
        hits.push_back(m);
      }
      out[i].revs.push_back(std::move(hits));
    }
  }
  return out;
}

constexpr double kBenchHealthPeriodS = 0.5;
constexpr int64_t kLedgerRounds = 3;
constexpr int64_t kLedgerSpacingNs = 200'000'000;

std::string WriteNodeConfig(const Options& o, const Spec& s, const std::string& path, int shard = -1) {
  YAML::Node root = YAML::LoadFile(o.config);
  YAML::Node tx0 = root["transmitters"][0];
  YAML::Node txs(YAML::NodeType::Sequence);
  for (int i = 0; i < s.ntx; ++i) {
    YAML::Node t = YAML::Clone(tx0);
    t["id"] = i + 1;
    t["rev_per_s"] = s.rate;
    const std::string chain = !s.chain.empty() ? s.chain : o.chain;
    if (!chain.empty()) {
      YAML::Node c(YAML::NodeType::Sequence);
      std::stringstream ss(chain);
      std::string x;
      while (std::getline(ss, x, chain.find('>') != std::string::npos ? '>' : ',')) c.push_back(x);
      t["chain"] = c;
    }
    txs.push_back(t);
  }
  root["transmitters"] = txs;
  if (!o.estimator.empty()) {
    YAML::Node tr = root["tracking"] ? root["tracking"] : YAML::Node(YAML::NodeType::Map);
    tr["estimator"] = o.estimator;
    root["tracking"] = tr;
  }
  YAML::Node node = root["node"] ? root["node"] : YAML::Node(YAML::NodeType::Map);
  if (!o.qos.empty())
    node["qos_file"] = o.qos;
  else
    node.remove("qos_file");  // Fast DDS defaults
  node["domain_id"] = o.domain;
  node["log_level"] = "warn";
  node["health_period_s"] = kBenchHealthPeriodS;  // the driver's loss ledger waits for one after the run
  if (!o.dispatch.empty()) node["dispatch"] = o.dispatch;
  if (o.prewarm >= 0) node["prewarm_lead_s"] = o.prewarm;
  if (o.queue_depth > 0) node["queue_depth"] = o.queue_depth;
  node["topic_prefix"] = o.prefix;
  if (s.secure) {
    YAML::Node sec(YAML::NodeType::Map);
    sec["identity_ca"] = o.security + "/identity_ca.pem";
    sec["identity_certificate"] = o.security + "/node/cert.pem";
    sec["private_key"] = o.security + "/node/key.pem";
    sec["permissions_ca"] = o.security + "/permissions_ca.pem";
    sec["governance"] = o.security + "/governance.p7s";
    sec["permissions"] = o.security + "/node/permissions.p7s";
    node["security"] = sec;
  } else {
    node.remove("security");
  }
  if (shard >= 0) {  // ids 1..N split into o.shards contiguous ranges
    const int lo = 1 + shard * s.ntx / o.shards, hi = (shard + 1) * s.ntx / o.shards;
    YAML::Node r(YAML::NodeType::Sequence);
    r.push_back(lo);
    r.push_back(hi);
    node["shard"]["ranges"].push_back(r);
    node["name"] = "lps_shard" + std::to_string(shard);
  }
  root["node"] = node;
  YAML::Emitter e;
  e << root;
  std::ofstream f(path);
  f << "# generated by lps_bench_e2e from " << o.config << "\n" << e.c_str() << "\n";
  return path;
}

// ---- pose reception
constexpr int64_t kPoseDeadlineNs = 100'000'000;

struct Rx : public fdds::DataReaderListener {
  static constexpr int kRing = 256;
  std::vector<int64_t> last_rx;  // per transmitter: receive time of its last pose (Drain's thread only)
  std::vector<uint64_t> rx_count;  // per transmitter: measured poses received (Drain's thread only)
  int64_t measure_start_ns = 0;  // written before first_measured is set
  int ntx = 1;
  std::vector<std::atomic<int64_t>> sweep_of, written_at;  // [tx * kRing + sweep % kRing]
  std::atomic<int64_t> first_measured{INT64_MAX};
  int64_t end_measured = INT64_MAX;  // sweeps >= this (the ledger's slow tail) count only in answered_all; set before publishing
  std::vector<int64_t> lat, in_leg, out_leg, solve;
  std::atomic<size_t> nlat{0};
  std::atomic<uint64_t> deadline_missed{0}, unmatched{0}, ok{0}, flagged{0}, failed{0}, duplicates{0}, digest{0};
  // The loss ledger (whole run, warm-up included): revolutions answered at
  // least once, and poses the pose reader knows it lost (DDS sample-lost
  // status: gaps in the node writer's sequence numbers).
  std::atomic<uint64_t> answered_all{0}, pose_samples_lost{0};
  std::string chain;  // of the first pose with a pose (else of the first pose)
  bool chain_ok = false;
  lps::msg::Pose p;

  explicit Rx(int n, size_t cap)
      : last_rx(n, 0), rx_count(n, 0), ntx(n), sweep_of(n * kRing), written_at(n * kRing), lat(cap), in_leg(cap), out_leg(cap), solve(cap) {
    for (auto& s : sweep_of) s = -1;
  }
  void Written(int tx, int64_t sweep, int64_t t) {
    const int k = (tx - 1) * kRing + static_cast<int>(sweep % kRing);
    written_at[k].store(t, std::memory_order_relaxed);
    sweep_of[k].store(sweep, std::memory_order_release);
  }
  void Drain(fdds::DataReader* r) {
    fdds::SampleInfo info;
    while (r->take_next_sample(&p, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      const int64_t now = MonoNs();
      const int64_t now_rt = RealNs();
      const int tx = p.transmitter_id();
      const int64_t sw = p.sweep();
      if (tx < 1 || tx > ntx || sw < 0) {
        ++unmatched;
        continue;
      }
      const int k = (tx - 1) * kRing + static_cast<int>(sw % kRing);
      if (sweep_of[k].load(std::memory_order_acquire) != sw) {
        ++unmatched;
        continue;
      }
      const int64_t w = written_at[k].exchange(0, std::memory_order_relaxed);
      if (w != 0) ++answered_all;
      if (w == 0 && sw >= first_measured.load(std::memory_order_acquire)) ++duplicates;  // answered already
      if (w == 0 || sw < first_measured.load(std::memory_order_acquire) || sw >= end_measured) continue;
      {
        uint64_t h = 1469598103934665603ULL;
        auto mix = [&h](uint64_t v) {
          for (int b = 0; b < 8; ++b) h = (h ^ ((v >> (8 * b)) & 0xff)) * 1099511628211ULL;
        };
        uint64_t bits[3];
        const double xyz[3] = {p.position().x(), p.position().y(), p.position().z()};
        std::memcpy(bits, xyz, sizeof bits);
        mix(static_cast<uint64_t>(tx));
        mix(static_cast<uint64_t>(sw));
        mix(static_cast<uint64_t>(p.status()));
        for (uint64_t b : bits) mix(b);
        digest.fetch_xor(h, std::memory_order_relaxed);
      }
      int64_t& last = last_rx[static_cast<size_t>(tx - 1)];
      const int64_t from = last > 0 ? last : measure_start_ns;
      if (now > from) deadline_missed += static_cast<uint64_t>((now - from) / kPoseDeadlineNs);
      last = now;
      ++rx_count[static_cast<size_t>(tx - 1)];
      const size_t i = nlat.fetch_add(1);
      if (i < lat.size()) {
        lat[i] = now - w;
        in_leg[i] = p.stamp_ns() - p.source_stamp_ns();
        out_leg[i] = now_rt - p.stamp_ns();
        solve[i] = p.solve_ns();
      }
      const auto st = p.status();
      if (st == lps::msg::OK) ++ok;
      else if (st == lps::msg::HIGH_RESIDUAL) ++flagged;
      else ++failed;
      if (chain.empty() || (!chain_ok && (st == lps::msg::OK || st == lps::msg::HIGH_RESIDUAL))) {
        chain = p.chain().to_string();
        chain_ok = st == lps::msg::OK || st == lps::msg::HIGH_RESIDUAL;
      }
    }
  }
  void on_data_available(fdds::DataReader* r) override { Drain(r); }
  void on_sample_lost(fdds::DataReader*, const fdds::SampleLostStatus& st) override {
    pose_samples_lost += static_cast<uint64_t>(st.total_count_change);
  }
};

// The node's Health, newest sample per (node name, page): the node side of
// the loss ledger.
struct HealthRx : public fdds::DataReaderListener {
  std::mutex m;
  std::map<std::pair<std::string, uint32_t>, lps::msg::Health> latest;
  lps::msg::Health h;
  void on_data_available(fdds::DataReader* r) override {
    fdds::SampleInfo info;
    while (r->take_next_sample(&h, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      std::lock_guard<std::mutex> l(m);
      latest[{h.node_name().to_string(), h.page()}] = h;
    }
  }
  // True when nodes >= n distinct node names have page 0 stamped after t_rt.
  bool FreshFrom(size_t n, int64_t t_rt) {
    std::lock_guard<std::mutex> l(m);
    size_t fresh = 0;
    for (const auto& [k, v] : latest) fresh += k.second == 0 && v.stamp_ns() > t_rt;
    return fresh >= n;
  }
};

double Pct(std::vector<int64_t>& v, double q) {
  if (v.empty()) return 0;
  const size_t i = std::min(v.size() - 1, static_cast<size_t>(std::ceil(q * static_cast<double>(v.size()))) - 1);
  return static_cast<double>(v[i]) * 1e-3;
}

Result RunCase(const Options& o, const lps::Config& cfg, const Spec& s, int index) {
  Result res;
  res.spec = s;
  const std::string tag = (o.label.empty() ? "" : o.label + "_") + s.target + (s.chain.empty() ? "" : "_chain") +
                          (s.secure ? "_sec" : "") + "_" + std::to_string(s.ntx) + "tx_" + std::to_string(static_cast<int>(s.rate)) +
                          "hz_" + std::to_string(index);
  const auto tracks = Simulate(cfg, s.ntx, s.rate, o.moving);

  Dds d;
  std::string err;
  lps::node::SecurityOptions sec;  // the driver's identity: the demo PKI's bench (publishes timing, reads pose)
  if (s.secure) {
    sec.enabled = true;
    sec.identity_ca = o.security + "/identity_ca.pem";
    sec.identity_certificate = o.security + "/bench/cert.pem";
    sec.private_key = o.security + "/bench/key.pem";
    sec.permissions_ca = o.security + "/permissions_ca.pem";
    sec.governance = o.security + "/governance.p7s";
    sec.permissions = o.security + "/bench/permissions.p7s";
    if (const std::string e = lps::node::CheckSecurityFiles(sec); !e.empty()) {
      res.error = "--security " + o.security + ": " + e;
      return res;
    }
  }
  if (!d.Create(o.domain, o.qos, o.prefix, &err, lps::node::SecurityProperties(sec))) {
    res.error = err;
    return res;
  }
  const size_t cap = static_cast<size_t>(s.ntx * s.rate * (s.duration + o.warmup_s + 2)) + 1024;
  Rx rx(s.ntx, cap);
  fdds::DataWriter* w = d.Writer(d.timing, "lps_timing_writer");
  const bool waitset = o.recv == "waitset";
  fdds::DataReader* r = waitset ? d.Reader(d.pose, "lps_pose_reader", &rx, fdds::StatusMask::none())
                               : d.Reader(d.pose, "lps_pose_reader", &rx);
  HealthRx hrx;
  fdds::DataReader* hr = s.target == "node" ? d.Reader(d.health, "lps_health_reader", &hrx) : nullptr;
  if (!w || !r || (s.target == "node" && !hr)) {
    res.error = "cannot create timing writer / pose reader / health reader";
    return res;
  }
  std::atomic<bool> stop_rx{false};
  std::thread ws_thread;
  if (waitset) {
    ws_thread = std::thread([&] {
      fdds::WaitSet ws;
      fdds::StatusCondition& c = r->get_statuscondition();
      c.set_enabled_statuses(fdds::StatusMask::data_available());
      ws.attach_condition(c);
      fdds::ConditionSeq active;
      while (!stop_rx)
        if (ws.wait(active, eprosima::fastrtps::Duration_t(0, 100000000)) == ReturnCode_t::RETCODE_OK) rx.Drain(r);
    });
  }

  std::vector<std::string> args;
  const std::string log = o.logdir + "/" + tag + ".log";
  const int nproc = s.target == "node" ? o.shards : 1;
  std::vector<pid_t> pids;
  std::vector<std::string> logs;
  if (s.target == "echo") {
    args = {o.echo_exe, "--domain", std::to_string(o.domain), "--prefix", o.prefix};
    if (!o.qos.empty()) args.insert(args.end(), {"--qos", o.qos});
    if (o.echo_waitset) args.push_back("--waitset");
    pids.push_back(Spawn(args, log));
    logs.push_back(log);
  } else {
    for (int k = 0; k < nproc; ++k) {
      const std::string stem = o.logdir + "/" + tag + (nproc > 1 ? "_shard" + std::to_string(k) : "");
      const std::string yaml = WriteNodeConfig(o, s, stem + ".yaml", nproc > 1 ? k : -1);
      // info: for the latency line lps_node logs at exit (nothing per sample)
      args = {o.node_exe, "--config", yaml, "--domain", std::to_string(o.domain), "--log-level", "info"};
      pids.push_back(Spawn(args, stem + ".log"));
      logs.push_back(stem + ".log");
    }
  }
  const pid_t pid = pids[0];
  res.shards = nproc;
  auto all_alive = [&] {
    for (pid_t q : pids)
      if (!Alive(q)) return false;
    return true;
  };
  auto stop_all = [&] {
    for (pid_t q : pids) Stop(q);
  };
  auto fail = [&](const std::string& e) {
    res.error = e + " (log " + logs[0] + ")";
    stop_rx = true;
    if (ws_thread.joinable()) ws_thread.join();
    d.sub->delete_datareader(r);  // before rx and hrx, their listeners, go out of scope
    if (hr) d.sub->delete_datareader(hr);
    stop_all();
    return res;
  };
  // Wait for discovery both ways.
  const int64_t t_wait = MonoNs();
  for (;;) {
    fdds::PublicationMatchedStatus pm;
    fdds::SubscriptionMatchedStatus sm;
    w->get_publication_matched_status(pm);
    r->get_subscription_matched_status(sm);
    if (pm.current_count >= nproc && sm.current_count >= nproc) break;
    if (!all_alive()) return fail("target exited before matching");
    if (MonoNs() - t_wait > 30'000'000'000LL) return fail("no match with the target within 30 s");
    usleep(20000);
  }
  usleep(300000);

  // Publish.
  // Node target: kLedgerRounds slow rounds (one per kLedgerSpacingNs) before
  // and after the measured run, outside it. A revolution lost at the very
  // start or end of a transmitter's stream has no received neighbour on one
  // side, so no receiver can see its gap; these make every loss of the run
  // visible to the node's counters (the loss ledger) without loading it.
  const int64_t head = s.target == "node" ? kLedgerRounds : 0;
  const double period_ns = 1e9 / s.rate;
  const int64_t warm_revs = static_cast<int64_t>(std::ceil(o.warmup_s * s.rate));
  const int64_t total_revs = warm_revs + static_cast<int64_t>(std::llround(s.duration * s.rate));
  const int64_t hub_base = 1'700'000'000'000'000'000LL;
  lps::msg::Timing m;
  m.hits().reserve(64);
  auto sleep_until = [](int64_t due) {
    timespec ts{static_cast<time_t>(due / 1000000000LL), static_cast<long>(due % 1000000000LL)};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
    }
  };
  // Revolution k of transmitter i + 1 (hub time k periods after hub_base).
  auto write_rev = [&](int i, int64_t k) {
    const int64_t t0 = hub_base + std::llround(static_cast<double>(k) * period_ns);
    const auto& hits = tracks[i].revs[k % tracks[i].revs.size()];
    m.transmitter_id(i + 1);
    m.sweep(k);
    auto& mh = m.hits();
    mh.resize(hits.size());
    for (size_t h = 0; h < hits.size(); ++h) {
      mh[h] = hits[h];
      mh[h].t0(t0);
      mh[h].t1(t0 + hits[h].t1());
      mh[h].t2(t0 + hits[h].t2());
    }
    m.source_stamp_ns(RealNs());
    const int64_t now = MonoNs();
    rx.Written(i + 1, k, now);
    w->write(&m);
    return now;
  };
  // Paced across the round as well: a burst of ntx samples at the node's
  // start lost its first samples before any had arrived, where neither a
  // sweep gap nor DDS's sample-lost count (which starts at the writer's
  // first received sample) can see them.
  auto slow_round = [&](int64_t k) {
    const int64_t t = MonoNs();
    for (int i = 0; i < s.ntx; ++i) {
      sleep_until(t + kLedgerSpacingNs * (i + 1) / s.ntx);
      write_rev(i, k);
    }
  };
  rx.end_measured = head + total_revs;
  for (int64_t k = 0; k < head; ++k) slow_round(k);
  const int64_t start = MonoNs() + 10'000'000;
  std::vector<double> cpu0(pids.size(), 0.0);
  int64_t wall0 = 0;
  for (int64_t k = head; k < head + total_revs; ++k) {
    if (k == head + warm_revs) {
      rx.measure_start_ns = MonoNs();
      rx.first_measured.store(k, std::memory_order_release);
      for (size_t q = 0; q < pids.size(); ++q) cpu0[q] = CpuSeconds(pids[q]);
      wall0 = MonoNs();
    }
    for (int i = 0; i < s.ntx; ++i) {
      const int64_t due = start + std::llround((static_cast<double>(k - head) + static_cast<double>(i) / s.ntx) * period_ns);
      sleep_until(due);
      const int64_t now = write_rev(i, k);
      if (now - due > 1'000'000) ++res.driver_late;
      if (k >= head + warm_revs) ++res.published;
    }
  }
  const int64_t publish_end_ns = MonoNs();
  const double wall = static_cast<double>(publish_end_ns - wall0) * 1e-9;
  std::vector<double> cpu1(pids.size(), 0.0);
  for (size_t q = 0; q < pids.size(); ++q) cpu1[q] = CpuSeconds(pids[q]);
  for (int64_t k = head + total_revs; k < 2 * head + total_revs; ++k) slow_round(k);
  const int64_t published_revs = 2 * head + total_revs;
  // Drain.
  const int64_t t_drain = MonoNs();
  while (rx.nlat.load() < res.published && MonoNs() - t_drain < static_cast<int64_t>(o.drain_s * 1e9)) usleep(10000);
  // The nodes' final Health (period kBenchHealthPeriodS): stamped after the
  // drain, so every counter includes every revolution of the run.
  if (hr) {
    // One period later than now: the node stamps a Health after taking its
    // snapshot, so a stamp just after now may still hold counts from before
    // the last pose's bookkeeping.
    const int64_t after = RealNs() + static_cast<int64_t>(kBenchHealthPeriodS * 1e9);
    const int64_t t_h = MonoNs();
    while (!hrx.FreshFrom(static_cast<size_t>(nproc), after) && MonoNs() - t_h < 4'000'000'000LL) usleep(20000);
    std::lock_guard<std::mutex> l(hrx.m);
    size_t fresh = 0;
    for (const auto& [k, h] : hrx.latest) {
      if (h.stamp_ns() <= after) continue;
      if (k.second == 0) {  // node-wide counters: once per node
        ++fresh;
        res.node_samples_in += h.samples_in();
        res.node_poses_out += h.poses_out();
        res.counted_to_node += h.samples_lost_in_dds() + h.samples_rejected_in_dds();
        res.counted_in_node += h.dropped_stale() + h.dropped_over_rate() + h.rejected_unknown_transmitter();
        res.counted_to_driver += h.pose_writes_failed();
        res.node_sweeps_missed += h.sweeps_missed();
      }
    }
    res.have_ledger = fresh >= static_cast<size_t>(nproc);
    const uint64_t per_tx_all = static_cast<uint64_t>(2 * kLedgerRounds + total_revs);
    for (const auto& [k, h] : hrx.latest) {
      if (h.stamp_ns() <= after) continue;
      for (const auto& t : h.transmitters()) {
        const uint64_t seen = t.samples_in() + t.sweeps_missed();
        if (seen != per_tx_all) ++res.tx_gap_mismatch;
        if (seen < per_tx_all) res.tx_gap_shortfall += per_tx_all - seen;
        res.tx_sweeps_backwards += t.sweeps_backwards() + t.sweeps_repeated();
        res.tx_sweep_jumps += t.sweep_jumps();
      }
    }
  }
  stop_rx = true;
  if (ws_thread.joinable()) ws_thread.join();
  const bool alive = all_alive();
  d.sub->delete_datareader(r);  // waits for a running listener: Rx's per-transmitter state is ours now
  if (hr) d.sub->delete_datareader(hr);  // before hrx goes out of scope
  stop_all();
  (void)pid;
  // Per transmitter: the deadline misses of one that went silent (or never
  // delivered) up to the end of publishing, which Drain, counting only when a
  // pose arrives, cannot see; and its unanswered revolutions.
  const uint64_t per_tx = static_cast<uint64_t>(total_revs - warm_revs);
  for (int i = 0; i < s.ntx; ++i) {
    const int64_t last = rx.last_rx[static_cast<size_t>(i)];
    const int64_t from = last > 0 ? last : rx.measure_start_ns;
    if (publish_end_ns > from) rx.deadline_missed += static_cast<uint64_t>((publish_end_ns - from) / kPoseDeadlineNs);
    const uint64_t got = rx.rx_count[static_cast<size_t>(i)];
    const uint64_t missing = per_tx > got ? per_tx - got : 0;
    res.unanswered += missing;
    res.unanswered_worst = std::max(res.unanswered_worst, missing);
    if (got == 0 && per_tx > 0) {
      ++res.silent_transmitters;
      if (res.silent_ids.size() < 20) res.silent_ids.push_back(i + 1);
    }
  }
  if (!alive) res.error = "target died during the run (log " + logs[0] + ")";
  ParseNodeLatency(logs[0], &res);
  res.published_all = static_cast<uint64_t>(published_revs) * static_cast<uint64_t>(s.ntx);
  res.answered_all = rx.answered_all;
  if (res.have_ledger) {
    auto diff = [](uint64_t a, uint64_t b) { return a > b ? a - b : 0; };
    res.lost_to_node = diff(res.published_all, res.node_samples_in);
    res.lost_in_node = diff(res.node_samples_in, res.node_poses_out);
    res.lost_to_driver = diff(res.node_poses_out, res.answered_all);
    res.counted_to_driver += rx.pose_samples_lost;
    res.silent_loss = diff(res.lost_to_node, res.counted_to_node) + diff(res.lost_in_node, res.counted_in_node) +
                      diff(res.lost_to_driver, res.counted_to_driver);
  }

  const size_t nrx = std::min(rx.nlat.load(), rx.lat.size());
  std::vector<int64_t> lat(rx.lat.begin(), rx.lat.begin() + nrx);
  std::sort(lat.begin(), lat.end());
  auto split = [&](std::vector<int64_t>& v, double* p50, double* p99) {
    v.resize(nrx);
    std::sort(v.begin(), v.end());
    *p50 = Pct(v, 0.5);
    *p99 = Pct(v, 0.99);
  };
  split(rx.in_leg, &res.in_p50, &res.in_p99);
  split(rx.out_leg, &res.out_p50, &res.out_p99);
  split(rx.solve, &res.solve_p50, &res.solve_p99);
  if (!lat.empty()) {
    const size_t n = lat.size(), tail = n - std::min(n, std::max<size_t>(1, n / 100));
    const size_t step = std::max<size_t>(1, tail / 1000);
    for (size_t i = 0; i < n; i += (i < tail ? step : 1))
      res.dist.emplace_back(static_cast<double>(lat[i]) * 1e-3, static_cast<double>(i + 1) / static_cast<double>(n));
    if (res.dist.back().second < 1.0) res.dist.emplace_back(static_cast<double>(lat.back()) * 1e-3, 1.0);
  }
  res.received = lat.size();
  res.lost = res.published > res.received ? res.published - res.received : 0;
  for (int64_t v : lat) res.late += v > static_cast<int64_t>(period_ns);
  res.deadline_missed = rx.deadline_missed;
  res.status_ok = rx.ok;
  res.status_flagged = rx.flagged;
  res.status_failed = rx.failed;
  res.chain = rx.chain;
  res.p50 = Pct(lat, 0.5);
  res.p90 = Pct(lat, 0.9);
  res.p99 = Pct(lat, 0.99);
  res.p999 = Pct(lat, 0.999);
  res.max = lat.empty() ? 0 : static_cast<double>(lat.back()) * 1e-3;
  double sum = 0;
  for (int64_t v : lat) sum += static_cast<double>(v);
  res.mean = lat.empty() ? 0 : sum / static_cast<double>(lat.size()) * 1e-3;
  res.cpu_pct = 0;
  for (size_t q = 0; q < pids.size(); ++q) {
    const double c = wall > 0 ? 100.0 * (cpu1[q] - cpu0[q]) / wall : 0;
    res.shard_cpu_pct.push_back(c);
    res.cpu_pct += c;  // all processes of the target together
  }
  res.duplicates = rx.duplicates;
  res.digest = rx.digest;
  res.ok = res.error.empty();
  return res;
}

std::string fmt_hex(uint64_t v) {
  char b[32];
  std::snprintf(b, sizeof b, "%016llx", static_cast<unsigned long long>(v));
  return b;
}

json ToJson(const Result& r) {
  return {{"target", r.spec.target}, {"security", r.spec.secure}, {"chain_override", r.spec.chain},   {"transmitters", r.spec.ntx}, {"rate_hz", r.spec.rate},
          {"duration_s", r.spec.duration}, {"ok", r.ok},             {"error", r.error},
          {"published", r.published},  {"received", r.received},     {"lost", r.lost},
          {"late", r.late},            {"deadline_missed", r.deadline_missed},
          {"driver_late", r.driver_late}, {"unanswered", r.unanswered}, {"unanswered_worst_transmitter", r.unanswered_worst},
          {"silent_transmitters", r.silent_transmitters}, {"silent_ids", r.silent_ids}, {"status_ok", r.status_ok}, {"status_high_residual", r.status_flagged},
          {"status_failed", r.status_failed}, {"chain", r.chain},
          {"latency_us", {{"p50", r.p50}, {"p90", r.p90}, {"p99", r.p99}, {"p99.9", r.p999}, {"max", r.max},
                          {"mean", r.mean}}},
          {"split_us", {{"in_p50", r.in_p50}, {"in_p99", r.in_p99}, {"out_p50", r.out_p50}, {"out_p99", r.out_p99},
                        {"solve_p50", r.solve_p50}, {"solve_p99", r.solve_p99}}},
          {"node_split_us", {{"inside_p50", r.inside_p50}, {"inside_p99", r.inside_p99},
                             {"before_p50", r.before_p50}, {"before_p99", r.before_p99}}},
          {"target_cpu_pct", r.cpu_pct}, {"shards", r.shards}, {"shard_cpu_pct", r.shard_cpu_pct},
          {"duplicates", r.duplicates}, {"pose_digest", fmt_hex(r.digest)},
          {"ledger", {{"have", r.have_ledger}, {"published", r.published_all}, {"answered", r.answered_all},
                      {"node_samples_in", r.node_samples_in}, {"node_poses_out", r.node_poses_out},
                      {"lost_to_node", r.lost_to_node}, {"counted_to_node", r.counted_to_node},
                      {"lost_in_node", r.lost_in_node}, {"counted_in_node", r.counted_in_node},
                      {"lost_to_driver", r.lost_to_driver}, {"counted_to_driver", r.counted_to_driver},
                      {"node_sweeps_missed", r.node_sweeps_missed}, {"silent", r.silent_loss},
                      {"tx_gap_mismatch", r.tx_gap_mismatch}, {"tx_gap_shortfall", r.tx_gap_shortfall},
                      {"tx_sweeps_backwards_or_repeated", r.tx_sweeps_backwards}, {"tx_sweep_jumps", r.tx_sweep_jumps}}},
          {"latency_distribution_us", r.dist}};
}

std::string Markdown(const Options& o, const std::vector<Result>& rs) {
  std::ostringstream s;
  char b[512];
  s << "| case | chain | published | lost | late | dl miss | p50 µs | p90 µs | p99 µs | p99.9 µs | max µs | CPU % |\n"
       "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n";
  for (const auto& r : rs) {
    std::snprintf(b, sizeof b, "| %s%s | %s | %llu | %llu | %llu | %llu | %.0f | %.0f | %.0f | %.0f | %.0f | %.1f |\n",
                  r.spec.Name().c_str(), r.ok ? "" : (" (" + r.error + ")").c_str(),
                  r.spec.target == "echo" ? "(echo)" : r.chain.c_str(), (unsigned long long)r.published,
                  (unsigned long long)r.lost, (unsigned long long)r.late, (unsigned long long)r.deadline_missed,
                  r.p50, r.p90, r.p99, r.p999, r.max, r.cpu_pct);
    s << b;
  }
  for (const auto& r : rs)
    if (r.unanswered > 0) {
      std::snprintf(b, sizeof b,
                    "\n%s: %llu revolutions never answered (worst transmitter %llu); %llu of %d transmitters got no pose.\n",
                    r.spec.Name().c_str(), (unsigned long long)r.unanswered, (unsigned long long)r.unanswered_worst,
                    (unsigned long long)r.silent_transmitters, r.spec.ntx);
      s << b;
    }
  // Node overhead over the echo baseline of the same (transmitters, rate).
  bool header = false;
  for (const auto& n : rs) {
    if (n.spec.target != "node" || !n.ok) continue;
    for (const auto& e : rs) {
      if (e.spec.target != "echo" || !e.ok || e.spec.ntx != n.spec.ntx || e.spec.rate != n.spec.rate) continue;
      if (!header) {
        s << "\nNode overhead over the echo baseline (same transmitters and rate). Split by the target's publish "
             "stamp: Δin = difference in (timing written -> target publishes), Δout = in (target publishes -> pose "
             "received); solve = the node's own Pose::solve_ns (chain time); rest p50 = Δin p50 - solve p50, the "
             "node's work outside the solver:\n\n"
             "| case | chain | Δp50 µs | Δp90 µs | Δp99 µs | Δin p50 | Δout p50 | solve p50 | solve p99 | rest p50 |\n"
             "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n";
        header = true;
      }
      std::snprintf(b, sizeof b, "| %dtx@%gHz | %s | %.0f | %.0f | %.0f | %.0f | %.0f | %.0f | %.0f | %.0f |\n",
                    n.spec.ntx, n.spec.rate, n.chain.c_str(), n.p50 - e.p50, n.p90 - e.p90, n.p99 - e.p99,
                    n.in_p50 - e.in_p50, n.out_p50 - e.out_p50, n.solve_p50, n.solve_p99,
                    n.in_p50 - e.in_p50 - n.solve_p50);
      s << b;
      break;
    }
  }
  (void)o;
  return s.str();
}

bool ParseSpec(const std::string& text, Spec* s) {
  std::vector<std::string> f;
  std::stringstream ss(text);
  std::string x;
  while (std::getline(ss, x, ':')) f.push_back(x);
  if (f.size() != 4) return false;
  if (f[0].size() > 4 && f[0].compare(f[0].size() - 4, 4, "+sec") == 0) {
    s->secure = true;
    f[0].resize(f[0].size() - 4);
  }
  const size_t slash = f[0].find('/');
  if (slash != std::string::npos) s->chain = f[0].substr(slash + 1), f[0] = f[0].substr(0, slash);
  if (f[0] != "node" && f[0] != "echo") return false;
  if (s->secure && f[0] != "node") return false;  // the echo baseline has no security flags
  try {
    s->target = f[0];
    s->ntx = std::stoi(f[1]);
    s->rate = std::stod(f[2]);
    s->duration = std::stod(f[3]);
  } catch (...) {
    return false;
  }
  return s->ntx >= 1 && s->ntx <= 1000 && s->rate > 0 && s->duration > 0;
}

}  // namespace

int main(int argc, char** argv) {
  signal(SIGPIPE, SIG_IGN);
  CLI::App app{"LPS end-to-end latency benchmark: timing -> lps_node (or lps_bench_echo) -> pose, over loopback"};
  Options o;
  const std::string exe_dir = lps::ExecutableDir();
  o.node_exe = exe_dir + "/lps_node";
  o.echo_exe = exe_dir + "/lps_bench_echo";
  o.config = lps::DefaultConfigPath();
  app.add_option("--case", o.cases,
                 "TARGET:TRANSMITTERS:RATE_HZ:SECONDS, TARGET echo | node | node/CHAIN (e.g. "
                 "node/closed_form_3pt>ml_refine) (repeatable)");
  app.add_option("--search", o.searches,
                 "TARGET:SECONDS: highest 1-transmitter rate (30 Hz doubling, then one bisection step) "
                 "without a lost pose and with at most 1 % late");
  app.add_option("--qos", o.qos, "Fast DDS XML profiles for driver, echo and node (default: lps_qos.xml beside "
                                 "the config; 'none' = Fast DDS defaults)");
  app.add_option("--recv", o.recv, "pose reception in the driver: listener | waitset")->check(CLI::IsMember({"listener", "waitset"}));
  app.add_flag("--echo-waitset", o.echo_waitset, "echo takes timing samples on a WaitSet thread");
  app.add_option("--config", o.config, "base configuration (default: " + o.config + ")");
  app.add_option("--queue-depth", o.queue_depth, "node.queue_depth override (worker and pool dispatch; default: the configuration's)");
  app.add_option("--prewarm", o.prewarm, "node.prewarm_lead_s override in seconds, 0 = off (default: the configuration's)");
  app.add_option("--dispatch", o.dispatch, "node.dispatch override: worker | inline | pool (default: the configuration's)")
      ->check(CLI::IsMember({"worker", "inline", "pool"}));
  app.add_option("--estimator", o.estimator, "tracking.estimator override: tracker | chain (default: the configuration's)")
      ->check(CLI::IsMember({"tracker", "chain"}));
  app.add_option("--chain", o.chain, "node chain override, comma-separated (default: the configuration's)");
  bool frozen = false;
  app.add_flag("--frozen", frozen,
               "freeze the pose over each revolution (default: each hit at the pose of its own instant, as the "
               "tracking twist assumes)");
  app.add_option("-d,--domain", o.domain, "DDS domain id (keep away from other runs)");
  app.add_option("--shards", o.shards,
                 "node cases: run this many lps_node processes, each serving a contiguous range of the transmitter "
                 "ids (node.shard); CPU is their sum (per process in the JSON)")
      ->check(CLI::Range(1, 16));
  app.add_option("--prefix", o.prefix, "topic prefix");
  app.add_option("--warmup", o.warmup_s, "seconds published before measuring");
  app.add_option("--out", o.out, "JSON results file");
  app.add_option("--md", o.md, "Markdown table file");
  app.add_option("--logdir", o.logdir, "directory for target logs and generated configs");
  app.add_option("--security", o.security,
                 "a scripts/make_demo_pki.sh directory: cases TARGET+sec (node+sec, node/CHAIN+sec) run the node "
                 "with its node identity and the driver with its bench identity");
  app.add_option("--label", o.label, "free text stored in the JSON (e.g. the profile variant)");
  app.add_option("--node", o.node_exe, "lps_node executable");
  app.add_option("--echo", o.echo_exe, "lps_bench_echo executable");
  CLI11_PARSE(app, argc, argv);
  o.moving = !frozen;

  if (o.qos.empty()) {
    const std::string beside = o.config.substr(0, o.config.rfind('/') + 1) + "lps_qos.xml";
    if (std::ifstream(beside).good()) o.qos = beside;
  } else if (o.qos == "none") {
    o.qos.clear();
  }
  o.qos = Abs(o.qos);
  o.config = Abs(o.config);
  o.logdir = Abs(o.logdir);
  o.security = Abs(o.security);
  {
    std::error_code ec;
    std::filesystem::create_directories(o.logdir, ec);
    if (ec) {
      std::fprintf(stderr, "lps_bench_e2e: --logdir %s: cannot create: %s\n", o.logdir.c_str(), ec.message().c_str());
      return 2;
    }
  }
  lps::Config cfg;
  try {
    cfg = lps::LoadConfig(o.config);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lps_bench_e2e: %s\n", e.what());
    return 2;
  }
  std::vector<Spec> specs;
  for (const auto& c : o.cases) {
    Spec s;
    if (!ParseSpec(c, &s)) {
      std::fprintf(stderr, "lps_bench_e2e: bad --case '%s' (TARGET:TRANSMITTERS:RATE_HZ:SECONDS)\n", c.c_str());
      return 2;
    }
    if (s.secure && o.security.empty()) {
      std::fprintf(stderr, "lps_bench_e2e: --case '%s' needs --security PKI_DIR (scripts/make_demo_pki.sh)\n", c.c_str());
      return 2;
    }
    specs.push_back(s);
  }
  std::fprintf(stderr, "lps_bench_e2e: CPU %s; qos %s; recv %s; domain %d\n", CpuModel().c_str(),
               o.qos.empty() ? "(Fast DDS defaults)" : o.qos.c_str(), o.recv.c_str(), o.domain);
  std::vector<Result> results;
  int index = 0;
  auto run = [&](const Spec& s) {
    std::fprintf(stderr, "lps_bench_e2e: %s ...\n", s.Name().c_str());
    Result r = RunCase(o, cfg, s, index++);
    std::fprintf(stderr,
                 "  %s published %llu received %llu lost %llu late %llu dl %llu | p50 %.0f p90 %.0f p99 %.0f p99.9 "
                 "%.0f max %.0f us | cpu %.1f%% %s | shards %d dup %llu digest %016llx\n",
                 r.ok ? "ok" : r.error.c_str(), (unsigned long long)r.published, (unsigned long long)r.received,
                 (unsigned long long)r.lost, (unsigned long long)r.late, (unsigned long long)r.deadline_missed, r.p50,
                 r.p90, r.p99, r.p999, r.max, r.cpu_pct, r.chain.c_str(), r.shards,
                 (unsigned long long)r.duplicates, (unsigned long long)r.digest);
    if (r.unanswered > 0) {
      std::string ids;
      for (int id : r.silent_ids) ids += (ids.empty() ? "" : ",") + std::to_string(id);
      std::fprintf(stderr, "  unanswered revolutions %llu (worst transmitter %llu); %llu transmitter(s) got no pose%s%s\n",
                   (unsigned long long)r.unanswered, (unsigned long long)r.unanswered_worst,
                   (unsigned long long)r.silent_transmitters, ids.empty() ? "" : ": ", ids.c_str());
    }
    if (r.have_ledger) {
      auto u = [](uint64_t v) { return static_cast<unsigned long long>(v); };
      std::fprintf(stderr,
                   "  loss ledger (whole run): published %llu, answered %llu; driver->node lost %llu counted %llu, "
                   "in the node lost %llu counted %llu, node->driver lost %llu counted %llu; silent %llu\n",
                   u(r.published_all), u(r.answered_all), u(r.lost_to_node), u(r.counted_to_node), u(r.lost_in_node),
                   u(r.counted_in_node), u(r.lost_to_driver), u(r.counted_to_driver), u(r.silent_loss));
    } else if (r.spec.target == "node") {
      std::fprintf(stderr, "  loss ledger: no fresh node health after the run (not checked)\n");
    }
    if (r.inside_p50 >= 0)
      std::fprintf(stderr, "  node's own split: source stamp -> taken p50 %.0f p99 %.0f us, inside the node p50 %.0f p99 %.0f us\n",
                   r.before_p50, r.before_p99, r.inside_p50, r.inside_p99);
    results.push_back(r);
    return r;
  };
  for (const auto& s : specs) run(s);
  json searches = json::array();
  for (const auto& text : o.searches) {
    const size_t c = text.find(':');
    Spec s;
    s.target = text.substr(0, c);
    if (const size_t sl = s.target.find('/'); sl != std::string::npos)
      s.chain = s.target.substr(sl + 1), s.target = s.target.substr(0, sl);
    s.duration = c == std::string::npos ? 5.0 : std::stod(text.substr(c + 1));
    double good = 0, bad = 0;
    // Sustained = every pose arrives (no drop) and at most 1 % arrive later than one period
    // (zero late would let one scheduler hiccup on a shared machine end the search).
    auto sustained = [](const Result& r) {
      return r.ok && r.lost == 0 && r.received > 0 && r.late * 100 <= r.published;
    };
    for (double rate = 30; rate <= 30 * 512; rate *= 2) {
      s.rate = rate;
      if (sustained(run(s))) good = rate;
      else {
        bad = rate;
        break;
      }
    }
    if (bad > 0 && good > 0) {
      s.rate = std::round((good + bad) / 2);
      if (sustained(run(s))) good = s.rate;
    }
    searches.push_back({{"target", s.target}, {"chain_override", s.chain}, {"max_sustained_rate_hz", good}, {"first_failed_rate_hz", bad}});
    std::fprintf(stderr, "lps_bench_e2e: %s sustains %g Hz (first failure at %g Hz)\n", s.target.c_str(), good, bad);
  }

  json j = {{"cpu", CpuModel()}, {"qos", o.qos.empty() ? "(Fast DDS defaults)" : o.qos}, {"recv", o.recv},
            {"echo_waitset", o.echo_waitset}, {"moving", o.moving}, {"label", o.label}, {"dispatch", o.dispatch}, {"estimator", o.estimator}, {"prewarm", o.prewarm}, {"queue_depth", o.queue_depth}, {"security_pki", o.security}, {"cases", json::array()},
            {"searches", searches}};
  for (const auto& r : results) j["cases"].push_back(ToJson(r));
  if (!o.out.empty()) std::ofstream(o.out) << j.dump(2) << "\n";
  const std::string md = Markdown(o, results);
  if (!o.md.empty()) std::ofstream(o.md) << md;
  std::printf("%s", md.c_str());
  bool all_ok = true;
  for (const auto& r : results) all_ok &= r.ok;
  return all_ok ? 0 : 1;
}
