// lps_echo: prints LPS poses live with their error against the simulated
// truth (when <prefix>truth is published) and their latency (receive time -
// the timing sample's publish time, same host clock). With --summary, after
// --duration seconds (or SIGINT) prints poses/s, median and worst position
// and angle error, median and p99 latency, and the deadline misses (from the
// node's health topic and this reader's own); --json prints it as JSON.
#include <lps_node/dds_common.h>
#include <lps_node/dds_qos.h>
#include <lps_node/security_cli.h>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <map>
#include <mutex>
#include <thread>
#include <unordered_map>

namespace fdds = eprosima::fastdds::dds;

namespace {

using namespace lps;
using namespace lps::node;
using eprosima::fastrtps::types::ReturnCode_t;

volatile std::sig_atomic_t g_stop = 0;
void OnSignal(int) { g_stop = 1; }

uint64_t Key(int tx, int64_t sweep) { return (static_cast<uint64_t>(static_cast<uint32_t>(tx)) << 40) ^ static_cast<uint64_t>(sweep); }

struct Store {
  std::mutex m;
  bool live = true;
  std::unordered_map<uint64_t, Pose> truth;
  std::unordered_map<uint64_t, Pose> pending;  // OK poses waiting for their truth
  std::map<std::string, uint64_t> by_status;
  std::map<int, std::map<std::string, uint64_t>> by_tx_status;
  std::map<int, std::string> chain;
  // Hits the node's tracker left out (Pose.hits_rejected), summed, and the
  // poses with at least one, per transmitter.
  std::map<int, uint64_t> hits_rejected, revolutions_with_rejected_hits;
  std::vector<double> pos_err, ang_err, latency_ms;
  uint64_t poses = 0;
  int64_t first_ns = 0, last_ns = 0;
  bool have_health = false;
  msg::Health health;  // the newest sample (node-wide counters are the same in every page)
  std::map<int32_t, msg::TransmitterHealth> health_tx;  // per transmitter, from every page
  // The newest health sample that arrived before some pose: its counters
  // cannot include the silence after the publisher stopped (a timing
  // deadline is missed only 50 ms after the last sample, and that sample's
  // pose came later), so the summary can tell misses while poses flowed from
  // those of the shutdown tail.
  bool health_fresh = false, have_live_health = false;
  msg::Health live_health;
  uint64_t own_deadline_missed = 0;

  void Match(const Pose& p, const Pose& t) {
    pos_err.push_back((p.T - t.T).norm());
    ang_err.push_back(RotationDistance(p.C, t.C));
  }
};

class PoseListener : public QosReaderListener {
 public:
  PoseListener(Store* s, QosWatch* q, const std::string& topic) : QosReaderListener(q, topic + " reader"), s_(s) {}
  void on_data_available(fdds::DataReader* r) override {
    fdds::SampleInfo info;
    while (r->take_next_sample(&m_, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      const int64_t now = HostNowNs();
      std::lock_guard<std::mutex> l(s_->m);
      ++s_->poses;
      if (s_->health_fresh) {
        s_->live_health = s_->health;
        s_->have_live_health = true;
        s_->health_fresh = false;
      }
      if (!s_->first_ns) s_->first_ns = now;
      s_->last_ns = now;
      const std::string st = StatusName(m_.status());
      ++s_->by_status[st];
      ++s_->by_tx_status[m_.transmitter_id()][st];
      s_->chain[m_.transmitter_id()] = m_.chain().to_string();
      if (m_.hits_rejected() > 0) {
        s_->hits_rejected[m_.transmitter_id()] += static_cast<uint64_t>(m_.hits_rejected());
        ++s_->revolutions_with_rejected_hits[m_.transmitter_id()];
      }
      const double lat = m_.source_stamp_ns() > 0 ? 1e-6 * static_cast<double>(now - m_.source_stamp_ns()) : -1;
      if (lat >= 0) s_->latency_ms.push_back(lat);
      const bool has_pose = m_.status() == msg::OK || m_.status() == msg::HIGH_RESIDUAL;
      double pe = -1, ae = -1;
      if (has_pose) {
        const Pose p = PoseOf(m_);
        const uint64_t k = Key(m_.transmitter_id(), m_.sweep());
        auto it = s_->truth.find(k);
        if (it != s_->truth.end()) {
          s_->Match(p, it->second);
          pe = s_->pos_err.back();
          ae = s_->ang_err.back();
          s_->truth.erase(it);
        } else {
          s_->pending[k] = p;
        }
      }
      if (s_->live) {
        if (has_pose)
          std::printf("tx %d sweep %lld %s  p = (%.4f, %.4f, %.4f) m  q = (%.5f, %.5f, %.5f, %.5f)  err %s  latency %.2f ms  hits rejected %d  [%s]\n",
                      m_.transmitter_id(), static_cast<long long>(m_.sweep()), st.c_str(), m_.position().x(),
                      m_.position().y(), m_.position().z(), m_.orientation().w(), m_.orientation().x(),
                      m_.orientation().y(), m_.orientation().z(),
                      pe >= 0 ? (std::to_string(pe * 1e3).substr(0, 6) + " mm " +
                                 std::to_string(ae / kArcsec).substr(0, 6) + "\"").c_str()
                              : "(no truth)",
                      lat, static_cast<int>(m_.hits_rejected()), m_.chain().c_str());
        else
          std::printf("tx %d sweep %lld %s: %s  hits rejected %d  [%s]\n", m_.transmitter_id(),
                      static_cast<long long>(m_.sweep()), st.c_str(), m_.message().c_str(),
                      static_cast<int>(m_.hits_rejected()), m_.chain().c_str());
      }
    }
  }
  void on_requested_deadline_missed(fdds::DataReader*, const fdds::RequestedDeadlineMissedStatus& st) override {
    std::lock_guard<std::mutex> l(s_->m);
    s_->own_deadline_missed += static_cast<uint64_t>(st.total_count_change);
  }

 private:
  Store* s_;
  msg::Pose m_;
};

class TruthListener : public QosReaderListener {
 public:
  TruthListener(Store* s, QosWatch* q, const std::string& topic) : QosReaderListener(q, topic + " reader"), s_(s) {}
  void on_data_available(fdds::DataReader* r) override {
    fdds::SampleInfo info;
    while (r->take_next_sample(&m_, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      std::lock_guard<std::mutex> l(s_->m);
      const uint64_t k = Key(m_.transmitter_id(), m_.sweep());
      const Pose t = PoseOf(m_);
      auto it = s_->pending.find(k);
      if (it != s_->pending.end()) {
        s_->Match(it->second, t);
        s_->pending.erase(it);
      } else {
        s_->truth[k] = t;
        if (s_->truth.size() > 20000) s_->truth.clear();  // unmatched truths (no node running)
      }
    }
  }

 private:
  Store* s_;
  msg::Truth m_;
};

class HealthListener : public QosReaderListener {
 public:
  HealthListener(Store* s, QosWatch* q, const std::string& topic) : QosReaderListener(q, topic + " reader"), s_(s) {}
  void on_data_available(fdds::DataReader* r) override {
    fdds::SampleInfo info;
    while (r->take_next_sample(&m_, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      std::lock_guard<std::mutex> l(s_->m);
      s_->health = m_;
      for (const auto& t : m_.transmitters()) s_->health_tx[t.transmitter_id()] = t;
      s_->have_health = true;
      s_->health_fresh = true;
    }
  }

 private:
  Store* s_;
  msg::Health m_;
};

double Pct(std::vector<double> v, double p) {
  if (v.empty()) return -1;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p * static_cast<double>(v.size() - 1) + 0.5))];
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Print LPS poses live, with error against truth and latency; --summary for statistics"};
  std::string config = DefaultConfigPath();
  int domain = -1;
  double duration = 0;
  bool summary = false, json = false, quiet = false;
  app.add_option("-c,--config", config, "configuration YAML (node section: domain, topics, QoS file)");
  app.add_option("-d,--domain", domain, "DDS domain id (overrides node.domain_id)");
  app.add_option("--duration", duration, "seconds to listen (0 = until SIGINT)");
  app.add_flag("--summary", summary, "print a summary at the end (implies --quiet unless --live)");
  app.add_flag("--json", json, "print the summary as JSON on stdout");
  bool live = false;
  app.add_flag("--live", live, "print every pose even with --summary");
  app.add_flag("-q,--quiet", quiet, "do not print every pose");
  SecurityFlags security;
  AddSecurityFlags(app, &security);
  CLI11_PARSE(app, argc, argv);
  if (json) summary = true;
  // stdout is for poses and the summary (--json is parsed): log lines go to stderr.
  spdlog::set_default_logger(spdlog::stderr_color_mt("lps_echo"));
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);

  Config cfg;
  NodeOptions opt;
  try {
    cfg = LoadConfig(config);
    security.Apply(&cfg);
    opt = ParseNodeOptions(cfg);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 2;
  }
  if (domain >= 0) opt.domain_id = domain;
  Store store;
  store.live = !quiet && (!summary || live);
  // Live lines are for a terminal or a pipe (tests/node_fault_*.sh stamp each
  // line as it arrives): line-buffered, so that a line is not held back in a
  // block buffer until later poses fill it (it was, for seconds after a
  // publisher stopped).
  if (store.live) std::setvbuf(stdout, nullptr, _IOLBF, 0);
  std::string err;
  auto part = LpsParticipant::Create(opt, "lps_echo", &err);
  if (!part) {
    std::fprintf(stderr, "lps_echo: %s\n", err.c_str());
    return 1;
  }
  QosWatch qos;  // incompatible-QoS events of the three readers: logged by policy name
  PoseListener pl(&store, &qos, opt.PoseTopic());
  TruthListener tl(&store, &qos, opt.TruthTopic());
  HealthListener hl(&store, &qos, opt.HealthTopic());
  auto* pr = part->CreateReader(part->pose(), opt.PoseReaderProfile(), &pl, fdds::StatusMask::all(), &err);
  auto* ur = pr ? part->CreateReader(part->truth(), opt.profiles.truth_reader, &tl, fdds::StatusMask::all(), &err) : nullptr;
  auto* hr = ur ? part->CreateReader(part->health(), opt.profiles.health_reader, &hl, fdds::StatusMask::all(), &err) : nullptr;
  if (!hr) {
    std::fprintf(stderr, "lps_echo: %s\n", err.c_str());
    return 1;
  }
  const auto t0 = std::chrono::steady_clock::now();
  while (!g_stop) {
    if (duration > 0 && std::chrono::steady_clock::now() - t0 >= std::chrono::duration<double>(duration)) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const bool own_deadline = !(pr->get_qos().deadline().period == eprosima::fastrtps::c_TimeInfinite);
  // Stop the listeners before reading the store.
  part->Delete(pr);
  part->Delete(ur);
  part->Delete(hr);
  if (!summary) return 0;

  std::lock_guard<std::mutex> l(store.m);
  const double span = store.last_ns > store.first_ns ? 1e-9 * static_cast<double>(store.last_ns - store.first_ns) : 0;
  nlohmann::json j;
  j["duration_s"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  j["poses"] = store.poses;
  j["poses_per_s"] = span > 0 ? static_cast<double>(store.poses - 1) / span : 0.0;
  j["by_status"] = store.by_status;
  j["matched_truth"] = store.pos_err.size();
  j["pos_err_median_mm"] = Pct(store.pos_err, 0.5) * 1e3;
  j["pos_err_max_mm"] = Pct(store.pos_err, 1.0) * 1e3;
  j["ang_err_median_arcsec"] = Pct(store.ang_err, 0.5) / kArcsec;
  j["ang_err_max_arcsec"] = Pct(store.ang_err, 1.0) / kArcsec;
  j["latency_median_ms"] = Pct(store.latency_ms, 0.5);
  j["latency_p99_ms"] = Pct(store.latency_ms, 0.99);
  j["echo_deadline_missed"] = store.own_deadline_missed;
  j["have_health"] = store.have_health;
  if (store.have_health) {
    const auto& h = store.health;
    j["deadline_missed_requested"] = h.requested_deadline_missed();
    j["deadline_missed_offered"] = h.offered_deadline_missed();
    if (store.have_live_health) {
      j["deadline_missed_requested_while_poses_arrived"] = store.live_health.requested_deadline_missed();
      j["deadline_missed_offered_while_poses_arrived"] = store.live_health.offered_deadline_missed();
    }
    j["samples_in"] = h.samples_in();
    j["rejected"] = h.rejected();
    j["dropped_stale"] = h.dropped_stale();
    j["sweeps_missed"] = h.sweeps_missed();
    j["health_hits_rejected"] = h.hits_rejected();
    j["samples_lost_in_dds"] = h.samples_lost_in_dds();
    j["rejected_unknown_transmitter"] = h.rejected_unknown_transmitter();
    j["reloads_ok"] = h.reloads_ok();
    j["reloads_failed"] = h.reloads_failed();
    j["survey_flags"] = h.survey_flags();
    j["pose_writes_failed"] = h.pose_writes_failed();
    j["flagged_receivers"] = nlohmann::json::array();
    for (const auto& f : h.flagged_receivers()) {
      nlohmann::json x;
      x["transmitter_id"] = f.transmitter_id();
      x["receiver_id"] = f.receiver_id();
      x["displacement_mm"] = {1e3 * f.displacement().x(), 1e3 * f.displacement().y(), 1e3 * f.displacement().z()};
      x["statistic"] = f.statistic();
      x["threshold"] = f.threshold();
      x["outliers"] = f.outliers();
      x["excluded"] = f.excluded();
      x["sweep"] = f.sweep();
      x["alternatives"] = f.alternatives();
      x["ambiguous"] = f.ambiguous();
      j["flagged_receivers"].push_back(x);
    }
    for (const auto& [id, t] : store.health_tx) {  // the node's own per-transmitter counters, all pages
      nlohmann::json x;
      x["samples_in"] = t.samples_in();
      x["poses_out"] = t.poses_out();
      x["poses_ok"] = t.poses_ok();
      x["dropped_stale"] = t.dropped_stale();
      x["dropped_over_rate"] = t.dropped_over_rate();
      x["sweeps_missed"] = t.sweeps_missed();
      x["sweeps_backwards"] = t.sweeps_backwards();
      x["sweep_jumps"] = t.sweep_jumps();
      x["duplicate_source_samples"] = t.duplicate_source_samples();
      x["hits_rejected"] = t.hits_rejected();
      x["rate_samples_in"] = t.rate_samples_in();
      x["rate_samples_used"] = t.rate_samples_used();
      x["rate_samples_late"] = t.rate_samples_late();
      x["rate_samples_rejected"] = t.rate_samples_rejected();
      x["rate_samples_unused"] = t.rate_samples_unused();
      x["solve_ns_p50"] = t.solve_ns_p50();
      x["solve_ns_p99"] = t.solve_ns_p99();
      j["health_transmitters"][std::to_string(t.transmitter_id())] = x;
    }
  }
  uint64_t hits_rejected = 0;
  for (const auto& [id, n] : store.hits_rejected) hits_rejected += n;
  j["hits_rejected"] = hits_rejected;  // summed over the poses received
  for (const auto& [id, st] : store.by_tx_status) {
    nlohmann::json t;
    t["by_status"] = st;
    t["chain"] = store.chain[id];
    t["hits_rejected"] = store.hits_rejected[id];
    t["revolutions_with_rejected_hits"] = store.revolutions_with_rejected_hits[id];
    j["transmitters"][std::to_string(id)] = t;
  }
  if (json) {
    std::printf("%s\n", j.dump(2).c_str());
    // Out before the DDS teardown and the exit handlers: a sanitizer's
    // report at exit ends the process without flushing stdio.
    std::fflush(stdout);
    return 0;
  }
  std::printf("lps_echo summary over %.1f s:\n", j["duration_s"].get<double>());
  std::printf("  poses            %llu (%.1f poses/s)", static_cast<unsigned long long>(store.poses), j["poses_per_s"].get<double>());
  for (const auto& [s, n] : store.by_status) std::printf("  %s %llu", s.c_str(), static_cast<unsigned long long>(n));
  std::printf("\n");
  for (const auto& [id, c] : store.chain)
    std::printf("  transmitter %d    chain %s, hits rejected by the tracker %llu (in %llu poses)\n", id, c.c_str(),
                static_cast<unsigned long long>(store.hits_rejected[id]),
                static_cast<unsigned long long>(store.revolutions_with_rejected_hits[id]));
  std::printf("  position error   median %.3f mm, worst %.3f mm (%zu matched to truth)\n",
              j["pos_err_median_mm"].get<double>(), j["pos_err_max_mm"].get<double>(), store.pos_err.size());
  std::printf("  angle error      median %.2f arcsec, worst %.2f arcsec\n", j["ang_err_median_arcsec"].get<double>(),
              j["ang_err_max_arcsec"].get<double>());
  std::printf("  latency          median %.3f ms, p99 %.3f ms (timing publish -> pose received)\n",
              j["latency_median_ms"].get<double>(), j["latency_p99_ms"].get<double>());
  if (store.have_health && store.have_live_health)
    std::printf("  deadline misses  %llu requested (timing in), %llu offered (pose out) while poses arrived "
                "(node health before the last pose); %llu / %llu by the end, the difference after the last pose\n",
                static_cast<unsigned long long>(store.live_health.requested_deadline_missed()),
                static_cast<unsigned long long>(store.live_health.offered_deadline_missed()),
                static_cast<unsigned long long>(store.health.requested_deadline_missed()),
                static_cast<unsigned long long>(store.health.offered_deadline_missed()));
  else if (store.have_health)
    std::printf("  deadline misses  %llu requested (timing in), %llu offered (pose out) by the end\n",
                static_cast<unsigned long long>(store.health.requested_deadline_missed()),
                static_cast<unsigned long long>(store.health.offered_deadline_missed()));
  if (store.have_health)
    std::printf("  node health      rejected %llu, dropped %llu, sweeps missing %llu, hits rejected %llu, pose writes failed %llu\n",
                static_cast<unsigned long long>(store.health.rejected()),
                static_cast<unsigned long long>(store.health.dropped_stale()),
                static_cast<unsigned long long>(store.health.sweeps_missed()),
                static_cast<unsigned long long>(store.health.hits_rejected()),
                static_cast<unsigned long long>(store.health.pose_writes_failed()));
  else
    std::printf("  deadline misses  (no health sample received)\n");
  if (store.have_health) {
    std::printf("  survey           %llu receiver(s) flagged so far, %zu now\n",
                static_cast<unsigned long long>(store.health.survey_flags()), store.health.flagged_receivers().size());
    for (const auto& f : store.health.flagged_receivers()) {
      std::string alt;
      for (const int a : f.alternatives()) alt += (alt.empty() ? "" : ", ") + std::to_string(a);
      std::printf("    transmitter %d receiver %d: moved by (%.3f, %.3f, %.3f) mm? chi2 %.1f > %.1f%s at sweep %lld, %s%s%s%s\n",
                  f.transmitter_id(), f.receiver_id(), 1e3 * f.displacement().x(), 1e3 * f.displacement().y(),
                  1e3 * f.displacement().z(), f.statistic(), f.threshold(), f.outliers() ? " (outlier hits)" : "",
                  static_cast<long long>(f.sweep()), f.excluded() ? "excluded" : "still used",
                  alt.empty() ? "" : (f.ambiguous() ? "; ambiguous: or receiver " : "; or receiver "), alt.c_str(),
                  alt.empty() ? "" : " (explain it almost as well)");
    }
  }
  if (!own_deadline)
    std::printf("  echo reader deadline misses: none requested (profile %s)\n", opt.PoseReaderProfile().c_str());
  else
    std::printf("  echo reader deadline misses %llu\n", static_cast<unsigned long long>(store.own_deadline_missed));
  std::fflush(stdout);
  return 0;
}
