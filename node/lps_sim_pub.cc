// lps_sim_pub: publishes simulated timings in real time on <prefix>timing, at
// each transmitter's rotation rate, for one or many transmitters moving along
// trajectories through the working volume, and the truth on <prefix>truth.
//
// Pausing (tests, demos): --pause-after S --pause-for S, or SIGUSR1 to toggle.
// While paused the rotors keep turning: those revolutions are not published
// (sweep numbers jump on resume), as when a hub link drops.
#include <lps_node/dds_common.h>
#include <lps_node/dds_qos.h>
#include <lps_node/security_cli.h>
#include <lps_node/sim_source.h>

#include <CLI/CLI.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <thread>

namespace fdds = eprosima::fastdds::dds;

namespace {
volatile std::sig_atomic_t g_stop = 0;
volatile std::sig_atomic_t g_toggle_pause = 0;
void OnSignal(int s) {
  if (s == SIGUSR1)
    g_toggle_pause = !g_toggle_pause;
  else
    g_stop = 1;
}
}  // namespace

int main(int argc, char** argv) {
  using namespace lps;
  using namespace lps::node;
  CLI::App app{"Publish simulated LPS timings (and truth) in real time over DDS"};
  std::string config = DefaultConfigPath();
  int domain = -1;
  std::vector<int> ids;
  double duration = 0, pause_after = -1, pause_for = 0, wait_match = 5;
  int64_t count = 0;
  SimSourceOptions so;
  bool quiet = false;
  app.add_option("-c,--config", config, "configuration YAML (transmitters, landmarks, node section)");
  app.add_option("-d,--domain", domain, "DDS domain id (overrides node.domain_id)");
  app.add_option("-t,--transmitters", ids, "transmitter ids to simulate (default: all configured)");
  app.add_option("--duration", duration, "seconds to run (0 = until --count or a signal)");
  app.add_option("-n,--count", count, "revolutions per transmitter (0 = unlimited)");
  app.add_option("--seed", so.seed, "random seed");
  app.add_option("--sigma-arcsec", so.sigma_arcsec, "hit-angle noise, arc-seconds (default: calibration's)");
  app.add_option("--speed", so.speed, "trajectory speed, m/s");
  app.add_option("--weave-deg", so.weave_deg, "heading weave amplitude, degrees (default: the trajectory's)");
  app.add_option("--dropout", so.dropout, "probability that a receiver is occluded in a revolution");
  app.add_option("--pause-after", pause_after, "pause publishing after this many seconds");
  app.add_option("--pause-for", pause_for, "pause length, seconds");
  app.add_option("--wait-match", wait_match, "seconds to wait for a timing reader before starting");
  double speedup = 1;
  app.add_option("--speedup", speedup,
                 "publish this many times faster than real time (the hub clock in the samples still advances one "
                 "period per revolution: a flood of valid revolutions, e.g. 333 = 10 kHz at 30 rev/s)")
      ->check(CLI::PositiveNumber);
  bool gyro = false;
  GyroSimOptions go;
  app.add_flag("--gyro", gyro, "also publish each transmitter's gyro on <prefix>rate, each revolution's before its timing");
  app.add_option("--gyro-rate-hz", go.rate_hz, "gyro samples per second")->check(CLI::Range(1.0, 100000.0));
  app.add_option("--gyro-sigma", go.sigma, "gyro white noise per sample and axis, rad/s")->check(CLI::NonNegativeNumber);
  app.add_option("--gyro-bias", go.bias, "constant gyro bias, rad/s (along (2, -1, 2) / 3)");
  app.add_flag("-q,--quiet", quiet, "no progress lines");
  SecurityFlags security;
  AddSecurityFlags(app, &security);
  CLI11_PARSE(app, argc, argv);

  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  std::signal(SIGUSR1, OnSignal);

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
  std::string err;
  // Incompatible readers are logged by policy name; declared
  // before the participant, whose writers use them until it is gone.
  QosWatch qos;
  QosWriterListener tl(&qos, opt.TimingTopic() + " writer"), ul(&qos, opt.TruthTopic() + " writer");
  auto part = LpsParticipant::Create(opt, "lps_sim_pub", &err);
  if (!part) {
    std::fprintf(stderr, "lps_sim_pub: %s\n", err.c_str());
    return 1;
  }
  fdds::DataWriter* tw =
      part->CreateWriter(part->timing(), opt.profiles.timing_writer, &tl, fdds::StatusMask::offered_incompatible_qos(), &err);
  fdds::DataWriter* uw =
      tw ? part->CreateWriter(part->truth(), opt.profiles.truth_writer, &ul, fdds::StatusMask::offered_incompatible_qos(), &err)
         : nullptr;
  fdds::DataWriter* gw = tw && uw && gyro ? part->CreateRateWriter(opt.profiles.rate_writer, &err) : nullptr;
  if (!tw || !uw || (gyro && !gw)) {
    std::fprintf(stderr, "lps_sim_pub: %s\n", err.c_str());
    return 1;
  }
  so.start_ns = HostNowNs();
  std::unique_ptr<SimSource> src;
  try {
    src = std::make_unique<SimSource>(cfg, ids, so);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lps_sim_pub: %s\n", e.what());
    return 2;
  }

  // Wait for a reader so that the first revolutions are not lost.
  const auto wait_until = std::chrono::steady_clock::now() + std::chrono::duration<double>(wait_match);
  fdds::PublicationMatchedStatus ms;
  while (!g_stop && std::chrono::steady_clock::now() < wait_until) {
    tw->get_publication_matched_status(ms);
    if (ms.current_count > 0) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  // This writer has matched, but the node's BEST_EFFORT timing reader
  // (config/lps_qos.xml) drops what arrives before it has matched this
  // writer in turn, which discovery does a moment later: let it settle.
  // With DDS Security the reader's side of the match follows its own
  // handshake steps (measured: the first revolution lost now and then with
  // 100 ms): wait longer.
  if (ms.current_count > 0) std::this_thread::sleep_for(std::chrono::milliseconds(opt.security.enabled ? 500 : 100));
  // A truth subscriber (lps_echo) discovered later than the node would miss
  // the first truths (VOLATILE): give it up to one more second.
  if (uw && ms.current_count > 0) {
    const auto one_more = std::chrono::steady_clock::now() + std::chrono::duration<double>(1.0);
    const auto truth_until = std::min(wait_until, one_more);
    fdds::PublicationMatchedStatus ts;
    while (!g_stop && std::chrono::steady_clock::now() < truth_until) {
      uw->get_publication_matched_status(ts);
      if (ts.current_count > 0) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }
  if (!quiet) {
    std::fprintf(stderr, "lps_sim_pub: domain %d, %zu transmitter(s) on %s", opt.domain_id, src->size(),
                 opt.TimingTopic().c_str());
    for (size_t i = 0; i < src->size(); ++i) std::fprintf(stderr, " [%d @ %.1f Hz]", src->id(i), 1.0 / src->period_s(i));
    std::fprintf(stderr, ", %d reader(s)\n", ms.current_count);
  }

  // Restart the simulated clock now that the readers are there.
  so.start_ns = HostNowNs();
  src = std::make_unique<SimSource>(cfg, ids, so);
  const auto t_start = std::chrono::steady_clock::now();
  msg::Timing tm;
  msg::Truth truth;
  msg::Rate rm;
  RateBatch rb;
  TimingSample ts;
  std::vector<int64_t> published(src->size(), 0);
  std::vector<std::vector<TimedRate>> gyro_of(src->size());  // of the revolution about to be generated
  int64_t total = 0, skipped = 0;
  bool paused = false;
  int last_toggle = 0;
  for (;;) {
    if (g_stop) break;
    const size_t i = src->Earliest();
    const double t = src->NextTime(i);
    if (duration > 0 && t / speedup >= duration) break;
    if (count > 0) {
      bool all = true;
      for (auto p : published) all &= (p >= count);
      if (all) break;
      if (published[i] >= count) {  // this one is done; let the others finish
        src->Next(i);
        continue;
      }
    }
    // A revolution is complete (and published) one period after its strobe.
    std::this_thread::sleep_until(t_start + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                                std::chrono::duration<double>((t + src->period_s(i)) / speedup)));
    if (gw) gyro_of[i] = src->GyroOfNext(i, go);
    SimRevolution r = src->Next(i);
    const bool timed_pause = pause_after >= 0 && t >= pause_after && t < pause_after + pause_for;
    if (g_toggle_pause != last_toggle) {
      last_toggle = g_toggle_pause;
      if (!quiet) std::fprintf(stderr, "lps_sim_pub: %s (SIGUSR1)\n", last_toggle ? "paused" : "resumed");
    }
    const bool now_paused = timed_pause || last_toggle;
    if (now_paused != paused && !quiet && !last_toggle)
      std::fprintf(stderr, "lps_sim_pub: %s at t = %.2f s\n", now_paused ? "paused" : "resumed", t);
    paused = now_paused;
    if (paused) {
      ++skipped;
      continue;
    }
    const int64_t now = HostNowNs();
    truth.transmitter_id(r.transmitter_id);
    truth.sweep(r.sweep);
    truth.t0_ns(r.t0);
    truth.stamp_ns(now);
    truth.position().x(r.truth.T.x());
    truth.position().y(r.truth.T.y());
    truth.position().z(r.truth.T.z());
    const Eigen::Quaterniond q = r.truth.Quaternion();
    truth.orientation().w(q.w());
    truth.orientation().x(q.x());
    truth.orientation().y(q.y());
    truth.orientation().z(q.z());
    uw->write(&truth);
    if (gw) {
      // This revolution's gyro, before its timing, in messages of at most MAX_RATE_SAMPLES.
      const std::vector<TimedRate>& all = gyro_of[i];
      rb.transmitter_id = r.transmitter_id;
      rb.source_stamp_ns = now;
      for (size_t k = 0; k < all.size(); k += msg::MAX_RATE_SAMPLES) {
        rb.samples.assign(all.begin() + static_cast<long>(k),
                          all.begin() + static_cast<long>(std::min<size_t>(all.size(), k + msg::MAX_RATE_SAMPLES)));
        ToMsg(rb, &rm);
        gw->write(&rm);
      }
    }
    ts.transmitter_id = r.transmitter_id;
    ts.sweep = r.sweep;
    ts.source_stamp_ns = now;
    ts.hits = r.hits;
    ToMsg(ts, &tm);
    tw->write(&tm);
    ++published[i];
    ++total;
  }
  if (!quiet)
    std::fprintf(stderr, "lps_sim_pub: published %lld revolutions (%lld skipped while paused) in %.2f s\n",
                 static_cast<long long>(total), static_cast<long long>(skipped),
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count());
  // Let reliable delivery of the last samples finish before leaving.
  tw->wait_for_acknowledgments(eprosima::fastrtps::Duration_t(1, 0));
  return 0;
}
