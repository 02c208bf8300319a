// lps_bench_filter: what it costs a shard node to not take other shards'
// timing samples, with Fast DDS 2.9's two mechanisms
// (bench/e2e/SCALE.md). Two processes over loopback (config/lps_qos.xml's
// participant, UDPv4): a publisher of N transmitters' Timing samples
// (6 hits each) at R Hz, and a reader that wants the first half of the ids:
//
//   none       reader takes every sample and drops the other half itself
//   cft_custom ContentFilteredTopic with a custom filter class on the
//              serialized key (lps_node's own filter, evaluated reader-side:
//              a Fast DDS writer cannot run a class it does not know)
//   cft_sql    ContentFilteredTopic, built-in DDSSQL "transmitter_id <= %0":
//              a Fast DDS writer would evaluate it itself (writer-side
//              filtering), but Fast DDS 2.9's SQL filter needs the type's
//              TypeObject, which LPS's fastddsgen build does not generate:
//              creating it fails (reported, exit 3)
//   partition  the publisher puts each half in its own partition (one writer
//              per partition: a change to the hub) and the reader's
//              subscriber is in the first only
//
// Reports the CPU seconds per second of both processes (getrusage) and the
// samples the reader took. Run: lps_bench_filter --mode cft_sql --tx 500.
#include "e2e_dds.h"

#include <lps/config.h>

#include <CLI/CLI.hpp>
#include <fastdds/dds/topic/ContentFilteredTopic.hpp>
#include <fastdds/dds/topic/IContentFilter.hpp>
#include <fastdds/dds/topic/IContentFilterFactory.hpp>

#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cstring>
#include <thread>

namespace {

using namespace lps::bench;
using eprosima::fastrtps::types::ReturnCode_t;

double CpuS() {
  rusage u;
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

struct KeyFilter : fdds::IContentFilter, fdds::IContentFilterFactory {
  int max_id;
  explicit KeyFilter(int m) : max_id(m) {}
  bool evaluate(const SerializedPayload& p, const FilterSampleInfo&, const GUID_t&) const override {
    if (!p.data || p.length < 8) return true;
    uint32_t u;
    std::memcpy(&u, p.data + 4, 4);
    if (!(p.data[1] & 1)) u = __builtin_bswap32(u);
    return static_cast<int>(u) <= max_id;
  }
  ReturnCode_t create_content_filter(const char*, const char*, const fdds::TopicDataType*, const char*,
                                     const ParameterSeq&, IContentFilter*& f) override {
    f = this;
    return ReturnCode_t::RETCODE_OK;
  }
  ReturnCode_t delete_content_filter(const char*, IContentFilter*) override { return ReturnCode_t::RETCODE_OK; }
};

struct Take : fdds::DataReaderListener {
  std::atomic<uint64_t> taken{0}, kept{0};
  int max_id = 0;
  lps::msg::Timing m;
  void on_data_available(fdds::DataReader* r) override {
    fdds::SampleInfo i;
    while (r->take_next_sample(&m, &i) == ReturnCode_t::RETCODE_OK)
      if (i.valid_data) {
        ++taken;
        if (m.transmitter_id() <= max_id) ++kept;
      }
  }
};

int Publisher(const std::string& qos, int domain, const std::string& mode, int ntx, double rate, double seconds) {
  Dds d;
  std::string err;
  if (!d.Create(domain, qos, "lps/", &err)) return std::fprintf(stderr, "%s\n", err.c_str()), 2;
  std::vector<fdds::DataWriter*> w;
  fdds::DataWriterQos q;
  d.pub->get_datawriter_qos_from_profile("lps_timing_writer", q);
  q.resource_limits().max_instances = ntx + 16;  // the profile's 256 would refuse the writes of the others
  q.resource_limits().max_samples = (ntx + 16) * 4;
  q.resource_limits().allocated_samples = (ntx + 16) * 4;
  if (mode == "partition") {
    for (int k = 0; k < 2; ++k) {
      fdds::PublisherQos pq;
      pq.partition().push_back(k == 0 ? "shard0" : "shard1");
      auto* p = d.participant->create_publisher(pq);
      w.push_back(p->create_datawriter(d.timing, q));
    }
  } else {
    w.push_back(d.pub->create_datawriter(d.timing, q));
  }
  for (auto* x : w)
    if (!x) return std::fprintf(stderr, "cannot create the timing writer\n"), 2;
  // Wait for the reader.
  for (int i = 0; i < 1000; ++i) {
    fdds::PublicationMatchedStatus st;
    w[0]->get_publication_matched_status(st);
    if (st.current_count > 0) break;
    usleep(10000);
  }
  usleep(500000);
  lps::msg::Timing m;
  m.hits().resize(6);
  for (int h = 0; h < 6; ++h) m.hits()[h].receiver_id(h + 1);
  const int64_t period = static_cast<int64_t>(1e9 / rate);
  const int64_t start = MonoNs();
  const double cpu0 = CpuS();
  const int64_t revs = static_cast<int64_t>(seconds * rate);
  for (int64_t k = 0; k < revs; ++k) {
    for (int i = 0; i < ntx; ++i) {
      const int64_t due = start + k * period + i * period / ntx;
      timespec ts{static_cast<time_t>(due / 1000000000LL), static_cast<long>(due % 1000000000LL)};
      while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
      }
      m.transmitter_id(i + 1);
      m.sweep(k);
      for (auto& h : m.hits()) h.t0(k * period), h.t1(k * period + 1000), h.t2(k * period + 2000);
      (mode == "partition" ? w[i < ntx / 2 ? 0 : 1] : w[0])->write(&m);
    }
  }
  const double wall = static_cast<double>(MonoNs() - start) * 1e-9;
  std::printf("publisher cpu %.3f\n", (CpuS() - cpu0) / wall);
  std::fflush(stdout);
  usleep(500000);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"cost of shard filtering: none | cft_custom | cft_sql | partition"};
  std::string mode = "cft_custom", qos = lps::DefaultConfigPath();
  qos = qos.substr(0, qos.rfind('/') + 1) + "lps_qos.xml";
  int domain = 89, ntx = 500;
  double rate = 30, seconds = 10;
  app.add_option("--mode", mode, "none | cft_custom | cft_sql | partition")
      ->check(CLI::IsMember({"none", "cft_custom", "cft_sql", "partition"}));
  app.add_option("--qos", qos, "Fast DDS XML profiles (lps_participant, lps_timing_writer/reader)");
  app.add_option("-d,--domain", domain, "DDS domain id");
  app.add_option("--tx", ntx, "transmitters (ids 1..N); the reader wants 1..N/2")->check(CLI::Range(2, 100000));
  app.add_option("--rate", rate, "revolutions per second per transmitter")->check(CLI::Range(1.0, 10000.0));
  app.add_option("--seconds", seconds, "measured publishing time")->check(CLI::Range(1.0, 3600.0));
  CLI11_PARSE(app, argc, argv);
  signal(SIGPIPE, SIG_IGN);
  int pipefd[2];
  if (pipe(pipefd) != 0) return 2;
  const pid_t child = fork();
  if (child == 0) {
    dup2(pipefd[1], 1);
    _exit(Publisher(qos, domain, mode, ntx, rate, seconds));
  }
  close(pipefd[1]);
  Dds d;
  std::string err;
  if (!d.Create(domain, qos, "lps/", &err)) return std::fprintf(stderr, "%s\n", err.c_str()), 2;
  Take take;
  take.max_id = ntx / 2;
  KeyFilter kf(ntx / 2);
  fdds::TopicDescription* topic = d.timing;
  fdds::Subscriber* sub = d.sub;
  if (mode == "cft_custom") {
    d.participant->register_content_filter_factory("BENCH_KEY", &kf);
    topic = d.participant->create_contentfilteredtopic("lps/timing_half", d.timing, "x", {}, "BENCH_KEY");
  } else if (mode == "cft_sql") {
    topic = d.participant->create_contentfilteredtopic("lps/timing_half", d.timing, "transmitter_id <= %0",
                                                       {std::to_string(ntx / 2)});
  } else if (mode == "partition") {
    fdds::SubscriberQos sq;
    sq.partition().push_back("shard0");
    sub = d.participant->create_subscriber(sq);
  }
  if (!topic || !sub) {
    std::fprintf(stderr, "cannot create the filtered topic / subscriber (cft_sql: no TypeObject for the type)\n");
    kill(child, SIGKILL);
    waitpid(child, nullptr, 0);
    return 3;
  }
  fdds::DataReaderQos rq;
  d.sub->get_datareader_qos_from_profile("lps_timing_reader", rq);
  rq.resource_limits().max_instances = ntx + 16;
  rq.resource_limits().max_samples = (ntx + 16) * 4;
  auto* r = sub->create_datareader(topic, rq, &take);
  if (!r) return std::fprintf(stderr, "cannot create the reader\n"), 2;
  // Measure while the publisher publishes: from its first sample to its end.
  while (take.taken.load() == 0) usleep(1000);
  const double cpu0 = CpuS();
  const int64_t t0 = MonoNs();
  char buf[256] = {0};
  FILE* f = fdopen(pipefd[0], "r");
  const bool got = f && std::fgets(buf, sizeof buf, f);
  const double wall = static_cast<double>(MonoNs() - t0) * 1e-9;
  const double cpu = (CpuS() - cpu0) / wall;
  waitpid(child, nullptr, 0);
  double pub_cpu = -1;
  if (got) std::sscanf(buf, "publisher cpu %lf", &pub_cpu);
  std::printf("{\"mode\": \"%s\", \"transmitters\": %d, \"rate_hz\": %g, \"seconds\": %.1f, \"reader_cpu_pct\": %.1f, "
              "\"publisher_cpu_pct\": %.1f, \"taken\": %llu, \"wanted\": %llu}\n",
              mode.c_str(), ntx, rate, wall, 100 * cpu, 100 * pub_cpu, (unsigned long long)take.taken.load(),
              (unsigned long long)take.kept.load());
  sub->delete_datareader(r);
  return 0;
}
