// lps_bench_pingpong: round-trip time of a pose-sized (~600 B) sample between
// two processes on one host, to measure what Fast DDS data-sharing delivery
// buys over the shared-memory transport (bench/e2e/pingpong/run_pingpong.sh).
//
//   lps_bench_pingpong --role pong --type unkeyed --profile ds_auto_rel &
//   lps_bench_pingpong --role ping --type unkeyed --profile ds_auto_rel --rate 30 --seconds 20
//
// ping writes <prefix>ping at --rate Hz, stamped with CLOCK_MONOTONIC; pong
// takes every sample and writes it back unchanged on <prefix>pong; ping takes
// the replies and prints one JSON line with the round-trip statistics.
// Both processes create their writer from the data_writer profile
// <profile>_writer and their reader from the data_reader profile
// <profile>_reader of --qos (default: profiles.xml next to this file).
// Any failure prints what failed on stderr (ping also prints a JSON line with
// "ok": false) and exits non-zero.
#include <pingpong.h>
#include <pingpongPubSubTypes.h>

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/log/Log.hpp>
#include <fastdds/dds/log/StdoutErrConsumer.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/DataWriterListener.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#ifndef LPS_PINGPONG_DEFAULT_QOS
#define LPS_PINGPONG_DEFAULT_QOS "profiles.xml"
#endif

namespace {

namespace fdds = eprosima::fastdds::dds;
using ReturnCode_t = eprosima::fastrtps::types::ReturnCode_t;

std::atomic<bool> g_stop{false};
void OnSignal(int) { g_stop = true; }

int64_t MonoNs() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

struct Options {
  std::string role;
  std::string type = "keyed";
  std::string profile = "ds_auto_rel";
  std::string qos = LPS_PINGPONG_DEFAULT_QOS;
  std::string prefix = "lps_pingpong/";
  int domain = 37;
  double seconds = 20.0;
  double rate = 30.0;
  double match_timeout = 15.0;
  double pong_timeout = 600.0;
};

// Any failure: thrown up to main, which reports it (after the destructors
// have deleted the DDS entities and their shared-memory files) and exits 2.
struct Failure {
  std::string what;
};
[[noreturn]] void Fail(const Options&, const std::string& what) { throw Failure{what}; }

// A clear message on stderr and, for ping, a JSON status line on stdout so
// that run_pingpong.sh can record why a combination failed.
void Report(const Options& o, const std::string& what) {
  fdds::Log::Flush();  // Fast DDS' own explanation (e.g. the data-sharing check) first
  std::fprintf(stderr, "lps_bench_pingpong (%s): %s\n", o.role.c_str(), what.c_str());
  if (o.role == "ping") {
    nlohmann::json j{{"ok", false},       {"variant", o.type + "/" + o.profile},
                     {"type", o.type},    {"profile", o.profile},
                     {"rate_hz", o.rate}, {"error", what}};
    std::printf("%s\n", j.dump().c_str());
    std::fflush(stdout);
  }
}

const char* DataSharingName(fdds::DataSharingKind k) {
  switch (k) {
    case fdds::DataSharingKind::AUTO: return "AUTO";
    case fdds::DataSharingKind::ON: return "ON";
    case fdds::DataSharingKind::OFF: return "OFF";
  }
  return "?";
}

const char* ReliabilityName(fdds::ReliabilityQosPolicyKind k) {
  return k == fdds::RELIABLE_RELIABILITY_QOS ? "RELIABLE" : "BEST_EFFORT";
}

// Shared-memory segments this process has mapped, from /proc/self/maps:
// fast_datasharing_* are data-sharing pools (our writer's own pool, plus the
// pool of every remote writer our reader is matched with by data-sharing);
// fastrtps_* (not *_el, *_port*) are shared-memory transport segments.
void CountShmMappings(int* datasharing, int* shm_transport) {
  std::ifstream maps("/proc/self/maps");
  std::set<std::string> ds, shm;
  std::string line;
  while (std::getline(maps, line)) {
    const auto slash = line.find("/dev/shm/");
    if (slash == std::string::npos) continue;
    const std::string name = line.substr(slash + 9);
    if (name.rfind("fast_datasharing", 0) == 0) {
      ds.insert(name);
    } else if (name.rfind("fastrtps_", 0) == 0 && name.find("port") == std::string::npos &&
               name.find("_el") == std::string::npos) {
      shm.insert(name);
    }
  }
  *datasharing = static_cast<int>(ds.size());
  *shm_transport = static_cast<int>(shm.size());
}

struct MatchCounter : public fdds::DataWriterListener {
  std::atomic<int> matched{0};
  void on_publication_matched(fdds::DataWriter*, const fdds::PublicationMatchedStatus& s) override {
    matched = s.current_count;
  }
};

// Participant, topics, writer and reader of one role.
template <typename PubSubT>
struct Endpoints {
  fdds::DomainParticipant* participant = nullptr;
  fdds::Publisher* pub = nullptr;
  fdds::Subscriber* sub = nullptr;
  fdds::DataWriter* writer = nullptr;
  fdds::DataReader* reader = nullptr;
  fdds::TypeSupport type{new PubSubT()};
  MatchCounter writer_matched;

  // `writer_out`, when given, receives the DataWriter before the DataReader
  // exists: a listener that writes (pong) must never see a sample before it
  // has somewhere to write it (the reader's listener runs on Fast DDS' own
  // thread as soon as the reader matches).
  void Create(const Options& o, const std::string& out_topic, const std::string& in_topic,
              fdds::DataReaderListener* reader_listener, std::atomic<fdds::DataWriter*>* writer_out = nullptr) {
    auto* f = fdds::DomainParticipantFactory::get_instance();
    if (f->load_XML_profiles_file(o.qos) != ReturnCode_t::RETCODE_OK) Fail(o, "cannot load XML profiles " + o.qos);
    participant = f->create_participant_with_profile(o.domain, "pp_participant");
    if (!participant) Fail(o, "cannot create participant from profile pp_participant (domain " +
                                  std::to_string(o.domain) + ")");
    if (type.register_type(participant) != ReturnCode_t::RETCODE_OK) Fail(o, "cannot register type");
    fdds::Topic* out = participant->create_topic(o.prefix + out_topic, type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
    fdds::Topic* in = participant->create_topic(o.prefix + in_topic, type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
    if (!out || !in) Fail(o, "cannot create topics");
    pub = participant->create_publisher(fdds::PUBLISHER_QOS_DEFAULT);
    sub = participant->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT);
    if (!pub || !sub) Fail(o, "cannot create publisher/subscriber");

    // Read the profiles first so that "profile missing" and "entity rejected
    // by Fast DDS" (e.g. data-sharing ON with a keyed type) are told apart.
    const std::string wp = o.profile + "_writer", rp = o.profile + "_reader";
    fdds::DataWriterQos wq;
    fdds::DataReaderQos rq;
    if (pub->get_datawriter_qos_from_profile(wp, wq) != ReturnCode_t::RETCODE_OK)
      Fail(o, "no data_writer profile " + wp + " in " + o.qos);
    if (sub->get_datareader_qos_from_profile(rp, rq) != ReturnCode_t::RETCODE_OK)
      Fail(o, "no data_reader profile " + rp + " in " + o.qos);
    writer = pub->create_datawriter_with_profile(out, wp, &writer_matched, fdds::StatusMask::publication_matched());
    if (!writer)
      Fail(o, std::string("Fast DDS refused to create the DataWriter from profile ") + wp + " (data_sharing " +
                  DataSharingName(wq.data_sharing().kind()) + ", type " + type.get_type_name() + ", keyed " +
                  (type->m_isGetKeyDefined ? "yes" : "no") + ")");
    if (writer_out) writer_out->store(writer, std::memory_order_release);
    reader = sub->create_datareader_with_profile(in, rp, reader_listener,
                                                 fdds::StatusMask::data_available() <<
                                                     fdds::StatusMask::subscription_matched());
    if (!reader)
      Fail(o, std::string("Fast DDS refused to create the DataReader from profile ") + rp + " (data_sharing " +
                  DataSharingName(rq.data_sharing().kind()) + ", type " + type.get_type_name() + ")");
  }

  bool Matched() {
    fdds::SubscriptionMatchedStatus s;
    if (reader->get_subscription_matched_status(s) != ReturnCode_t::RETCODE_OK) return false;
    return writer_matched.matched > 0 && s.current_count > 0;
  }

  ~Endpoints() {
    if (participant) {
      participant->delete_contained_entities();
      fdds::DomainParticipantFactory::get_instance()->delete_participant(participant);
    }
  }
};

// pong: write every taken sample back, unchanged.
template <typename SampleT>
struct Echo : public fdds::DataReaderListener {
  std::atomic<fdds::DataWriter*> writer{nullptr};  // set by Endpoints::Create before the reader exists
  SampleT sample;
  std::atomic<uint64_t> echoed{0}, write_errors{0};
  void on_data_available(fdds::DataReader* r) override {
    fdds::DataWriter* w = writer.load(std::memory_order_acquire);
    fdds::SampleInfo info;
    while (r->take_next_sample(&sample, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      if (w && w->write(&sample)) {
        ++echoed;
      } else {
        ++write_errors;
      }
    }
  }
};

template <typename SampleT, typename PubSubT>
int RunPong(const Options& o) {
  Echo<SampleT> echo;
  Endpoints<PubSubT> ep;
  ep.Create(o, "pong", "ping", &echo, &echo.writer);
  std::fprintf(stderr, "lps_bench_pingpong pong: type %s profile %s domain %d, ready\n", o.type.c_str(),
               o.profile.c_str(), o.domain);
  const int64_t deadline = MonoNs() + static_cast<int64_t>(o.pong_timeout * 1e9);
  while (!g_stop && MonoNs() < deadline) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  int ds = 0, shm = 0;
  CountShmMappings(&ds, &shm);
  std::fprintf(stderr,
               "lps_bench_pingpong pong: %llu echoed, %llu write errors, mapped %d data-sharing / %d SHM-transport "
               "segments\n",
               static_cast<unsigned long long>(echo.echoed.load()),
               static_cast<unsigned long long>(echo.write_errors.load()), ds, shm);
  return echo.write_errors > 0 ? 1 : 0;
}

// ping: collect round trips. Warm-up samples have seq < 0 and are not counted.
template <typename SampleT>
struct Collector : public fdds::DataReaderListener {
  SampleT sample;
  std::mutex mu;
  std::vector<int64_t> rtt_ns;       // by seq, -1 = no reply yet
  std::atomic<uint64_t> warmup_replies{0};
  uint64_t duplicates = 0, unexpected = 0;
  void on_data_available(fdds::DataReader* r) override {
    fdds::SampleInfo info;
    while (r->take_next_sample(&sample, &info) == ReturnCode_t::RETCODE_OK) {
      const int64_t now = MonoNs();
      if (!info.valid_data) continue;
      const int64_t seq = sample.seq();
      if (seq < 0) {
        ++warmup_replies;
        continue;
      }
      std::lock_guard<std::mutex> lock(mu);
      if (static_cast<size_t>(seq) >= rtt_ns.size()) {
        ++unexpected;
      } else if (rtt_ns[static_cast<size_t>(seq)] >= 0) {
        ++duplicates;
      } else {
        rtt_ns[static_cast<size_t>(seq)] = now - sample.stamp_ns();
      }
    }
  }
};

double PercentileUs(const std::vector<int64_t>& sorted, double p) {
  if (sorted.empty()) return 0.0;
  size_t rank = static_cast<size_t>(p / 100.0 * static_cast<double>(sorted.size()) + 0.999999);
  rank = std::clamp<size_t>(rank, 1, sorted.size());
  return static_cast<double>(sorted[rank - 1]) / 1000.0;
}

void SleepUntil(int64_t t_ns) {
  timespec ts{static_cast<time_t>(t_ns / 1000000000LL), static_cast<long>(t_ns % 1000000000LL)};
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR && !g_stop) {
  }
}

template <typename SampleT, typename PubSubT>
int RunPing(const Options& o) {
  if (o.rate <= 0 || o.seconds <= 0) Fail(o, "--rate and --seconds must be positive");
  const size_t n = static_cast<size_t>(o.rate * o.seconds + 0.5);
  Collector<SampleT> col;
  col.rtt_ns.assign(n, -1);
  Endpoints<PubSubT> ep;
  ep.Create(o, "ping", "pong", &col);

  // Both our endpoints matched...
  const int64_t match_deadline = MonoNs() + static_cast<int64_t>(o.match_timeout * 1e9);
  while (!ep.Matched()) {
    if (g_stop || MonoNs() > match_deadline) Fail(o, "ping and pong endpoints did not match (is pong running?)");
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  // ...and the pong's writer has matched our reader: a warm-up sample comes back.
  SampleT s;
  s.id(1);
  std::fill(s.payload().begin(), s.payload().end(), 0.5);
  int64_t warm_seq = -1;
  while (col.warmup_replies < 3) {
    if (g_stop || MonoNs() > match_deadline) Fail(o, "no warm-up reply from pong");
    s.seq(warm_seq--);
    s.stamp_ns(MonoNs());
    if (!ep.writer->write(&s)) Fail(o, "DataWriter::write failed (warm-up)");
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // let stray warm-up replies drain

  const int64_t period = static_cast<int64_t>(1e9 / o.rate);
  const int64_t t0 = MonoNs();
  uint64_t sent = 0, write_errors = 0;
  for (size_t i = 0; i < n && !g_stop; ++i) {
    SleepUntil(t0 + static_cast<int64_t>(i) * period);
    s.seq(static_cast<int64_t>(i));
    s.stamp_ns(MonoNs());
    if (ep.writer->write(&s)) {
      ++sent;
    } else {
      ++write_errors;
    }
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // last replies

  int ds = 0, shm = 0;
  CountShmMappings(&ds, &shm);
  fdds::DataWriterQos wq = ep.writer->get_qos();
  fdds::DataReaderQos rq = ep.reader->get_qos();

  std::vector<int64_t> rtts;
  uint64_t duplicates = 0, unexpected = 0;
  {
    std::lock_guard<std::mutex> lock(col.mu);
    for (int64_t v : col.rtt_ns)
      if (v >= 0) rtts.push_back(v);
    duplicates = col.duplicates;
    unexpected = col.unexpected;
  }
  std::sort(rtts.begin(), rtts.end());
  double mean = 0;
  for (int64_t v : rtts) mean += static_cast<double>(v);
  if (!rtts.empty()) mean /= static_cast<double>(rtts.size()) * 1000.0;

  nlohmann::json j{
      {"ok", true},
      {"variant", o.type + "/" + o.profile},
      {"type", o.type},
      {"profile", o.profile},
      {"rate_hz", o.rate},
      {"seconds", o.seconds},
      {"sample_bytes", ep.type->m_typeSize},
      {"sent", sent},
      {"write_errors", write_errors},
      {"received", rtts.size()},
      {"lost", sent - rtts.size()},
      {"duplicates", duplicates},
      {"unexpected", unexpected},
      {"p50_us", PercentileUs(rtts, 50)},
      {"p90_us", PercentileUs(rtts, 90)},
      {"p99_us", PercentileUs(rtts, 99)},
      {"max_us", rtts.empty() ? 0.0 : static_cast<double>(rtts.back()) / 1000.0},
      {"mean_us", mean},
      {"writer_data_sharing", DataSharingName(wq.data_sharing().kind())},
      {"writer_reliability", ReliabilityName(wq.reliability().kind)},
      {"reader_reliability", ReliabilityName(rq.reliability().kind)},
      {"datasharing_segments_mapped", ds},
      {"shm_transport_segments_mapped", shm},
  };
  std::printf("%s\n", j.dump().c_str());
  std::fflush(stdout);
  return write_errors > 0 ? 1 : 0;
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  CLI::App app{"LPS data-sharing vs shared-memory transport round-trip benchmark (two processes)"};
  app.add_option("--role", o.role, "ping (drives, measures, prints JSON) or pong (echoes)")
      ->required()
      ->check(CLI::IsMember({"ping", "pong"}));
  app.add_option("--type", o.type, "sample type")->check(CLI::IsMember({"keyed", "unkeyed"}))->capture_default_str();
  app.add_option("--profile", o.profile, "XML profile NAME: uses data_writer NAME_writer and data_reader NAME_reader")
      ->capture_default_str();
  app.add_option("--qos", o.qos, "Fast DDS XML profiles file")->capture_default_str();
  app.add_option("-d,--domain", o.domain, "DDS domain id")->capture_default_str();
  app.add_option("--prefix", o.prefix, "topic prefix")->capture_default_str();
  app.add_option("--seconds", o.seconds, "ping: measurement duration")->capture_default_str();
  app.add_option("--rate", o.rate, "ping: samples per second")->capture_default_str();
  app.add_option("--match-timeout", o.match_timeout, "ping: seconds to wait for the pong")->capture_default_str();
  app.add_option("--pong-timeout", o.pong_timeout, "pong: exit after this many seconds")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);

  // Fast DDS errors (e.g. why an entity was refused) to stderr; stdout stays JSON only.
  fdds::Log::ClearConsumers();
  fdds::Log::RegisterConsumer(std::make_unique<fdds::StdoutErrConsumer>());
  fdds::Log::SetVerbosity(fdds::Log::Warning);

  int rc = 0;
  try {
    if (o.role == "pong") {
      rc = o.type == "keyed" ? RunPong<lps::pingpong::KeyedSample, lps::pingpong::KeyedSamplePubSubType>(o)
                             : RunPong<lps::pingpong::UnkeyedSample, lps::pingpong::UnkeyedSamplePubSubType>(o);
    } else {
      rc = o.type == "keyed" ? RunPing<lps::pingpong::KeyedSample, lps::pingpong::KeyedSamplePubSubType>(o)
                             : RunPing<lps::pingpong::UnkeyedSample, lps::pingpong::UnkeyedSamplePubSubType>(o);
    }
  } catch (const Failure& f) {
    Report(o, f.what);
    rc = 2;
  }
  fdds::Log::Flush();
  return rc;
}
