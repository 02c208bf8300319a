// lps_bench_echo: the pass-through baseline of the end-to-end benchmark.
// Takes every <prefix>timing sample and republishes, without solving, a
// pose-sized <prefix>pose sample with the same (transmitter_id, sweep), using
// the same XML profiles as lps_node. The driver's latency against this process
// is the DDS cost alone.
//
//   lps_bench_echo --domain 77 --qos config/lps_qos.xml [--waitset]
#include "e2e_dds.h"

#include <CLI/CLI.hpp>

#include <atomic>
#include <csignal>
#include <thread>

namespace {

using namespace lps::bench;

std::atomic<bool> g_stop{false};
void OnSignal(int) { g_stop = true; }

struct Echo : public fdds::DataReaderListener {
  fdds::DataWriter* writer = nullptr;
  lps::msg::Timing in;
  lps::msg::Pose out;
  std::string chain;
  uint64_t echoed = 0;

  void Init() {
    out.status(lps::msg::OK);
    out.chain(chain);
    out.orientation().w(1.0);
    out.receivers_used(6);
  }
  void Drain(fdds::DataReader* r) {
    fdds::SampleInfo info;
    while (r->take_next_sample(&in, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      out.transmitter_id(in.transmitter_id());
      out.sweep(in.sweep());
      out.source_stamp_ns(in.source_stamp_ns());
      out.t0_ns(in.hits().empty() ? 0 : in.hits()[0].t0());
      out.stamp_ns(RealNs());  // CLOCK_REALTIME, as lps_node (idl/lps.idl)
      out.receivers_used(static_cast<int32_t>(in.hits().size()));
      writer->write(&out);
      ++echoed;
    }
  }
  void on_data_available(fdds::DataReader* r) override { Drain(r); }
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"LPS end-to-end baseline: republish each timing sample as a pose-sized sample, no solving"};
  int domain = 77;
  std::string qos, prefix = "lps/", chain = "closed_form_3pt";
  bool waitset = false;
  app.add_option("-d,--domain", domain, "DDS domain id");
  app.add_option("--qos", qos, "Fast DDS XML profiles (profile names as lps_node's); empty = defaults");
  app.add_option("--prefix", prefix, "topic prefix");
  app.add_option("--chain", chain, "chain string written into each pose (sample size as the node's)");
  app.add_flag("--waitset", waitset, "take samples on a WaitSet thread instead of the listener");
  CLI11_PARSE(app, argc, argv);
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);

  Dds d;
  std::string err;
  if (!d.Create(domain, qos, prefix, &err)) {
    std::fprintf(stderr, "lps_bench_echo: %s\n", err.c_str());
    return 1;
  }
  Echo echo;
  echo.chain = chain;
  echo.Init();
  echo.writer = d.Writer(d.pose, "lps_pose_writer");
  fdds::DataReader* reader = waitset ? d.Reader(d.timing, "lps_timing_reader", nullptr, fdds::StatusMask::none())
                                    : d.Reader(d.timing, "lps_timing_reader", &echo);
  if (!echo.writer || !reader) {
    std::fprintf(stderr, "lps_bench_echo: cannot create reader/writer\n");
    return 1;
  }
  std::fprintf(stderr, "lps_bench_echo: domain %d, qos %s, %s\n", domain, qos.empty() ? "(defaults)" : qos.c_str(),
               waitset ? "waitset" : "listener");
  if (waitset) {
    fdds::WaitSet ws;
    fdds::StatusCondition& cond = reader->get_statuscondition();
    cond.set_enabled_statuses(fdds::StatusMask::data_available());
    ws.attach_condition(cond);
    fdds::ConditionSeq active;
    while (!g_stop) {
      if (ws.wait(active, eprosima::fastrtps::Duration_t(0, 200000000)) == ReturnCode_t::RETCODE_OK) echo.Drain(reader);
    }
  } else {
    while (!g_stop) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  std::fprintf(stderr, "lps_bench_echo: %llu samples echoed\n", static_cast<unsigned long long>(echo.echoed));
  return 0;
}
