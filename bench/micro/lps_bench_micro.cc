// lps_bench_micro: solver micro-benchmarks (bench/README.md).
//
// Every solver plugin found by lps::PluginHost (as the node loads them) is
// timed on simulated revolutions of the reference calibration (config/lps.yaml)
// for 3, 6, 12 and 24 receivers, noise sigma = 2 arc-seconds, plus the forward
// model, the timing->angle conversion and the solver chains through
// lps::Pipeline. Plugins that are not built are reported (stderr and the JSON
// context key "lps_missing_plugins") and skipped.
//
// Scenarios (all seeded, identical on every run):
//  - Receivers: the six reference landmarks first (ids 1-6), then 60 extra
//    landmarks (ids 7-66) drawn uniformly on the four walls of the
//    8 m x 6 m x 2.5 m room (x in {0, 8} or y in {0, 6}, wall chosen with
//    probability proportional to its length, height uniform in 0.2-2.5 m),
//    seed kLandmarkSeed. A revolution with N receivers uses the first N
//    landmarks (by id) visible from its pose, so 6 = the reference landmarks.
//  - 6-DoF poses: lps::RandomPose (uniform in lps::Volume, any yaw, pitch and
//    roll within +-10 deg), frozen over the revolution; timings from
//    lps::Simulator (sigma 2", integer-ns timings) turned into angles by
//    lps::TimingToAngles. kRevs revolutions per scenario, cycled.
//  - Planar poses (solvers whose plugin declares planar_only, lps::SolverNeeds):
//    pitch = roll = 0, height 1.2 m, and calib.height = 1.2 m.
//  - Prior: every solver gets SolveInput::prior = the truth perturbed by a
//    seeded 5 cm translation (random direction) and a 1 deg rotation (random
//    axis), standing in for the tracked pose (wMPS eq. 30).
//  - Chains (lps::Pipeline, the configured chain and closed_form_3pt>ml_refine)
//    run on consecutive revolutions of lps::CircleWeave (defaults: 0.2 m/s,
//    yaw rate up to 0.5 rad/s) with the pipeline's own tracking and twist:
//    `frozen` = pose frozen at each strobe, `moving` = each hit at the pose of
//    its own instant.
//
// Counters: success (fraction with a pose, OK or HIGH_RESIDUAL, within 1 cm of
// the truth), high_residual (fraction flagged HIGH_RESIDUAL), iters
// (mean SolveResult::iterations), pos_err_mm (RMS over successes), allocs
// (heap allocations per solve after warm-up: every malloc/calloc/realloc,
// which includes operator new and Eigen's dynamic matrices) and news (the
// operator new share of them).
//
// Own flags (before the Google Benchmark ones):
//   --lps_plugin_dir=DIR   plugin directory (default PluginHost::DefaultPluginDir())
//   --lps_config=FILE      configuration (default lps::DefaultConfigPath())
//   --lps_opt=SOLVER.KEY=VALUE  extra solver option (repeatable)
//   --lps_chain=A>B        extra chain to run through lps::Pipeline (repeatable)
// Set LPS_BENCH_ALLOC_TRAP=1 to call lps_bench_alloc_trap() on every heap
// allocation inside a timed loop (break on it in gdb to find the call site).
#include <benchmark/benchmark.h>

#include <lps/config.h>
#include <lps/model.h>
#include <lps/pipeline.h>
#include <lps/plugin_host.h>
#include <lps/simulator.h>
#include <lps/solver.h>
#include <lps/timing.h>
#include <lps/tracker.h>
#include <lps_node/node_core.h>
#include <lps_node/sim_source.h>

#include <dlfcn.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <memory>
#include <new>
#include <random>
#include <string>
#include <thread>
#include <vector>

// ---------------------------------------------------------------------------
// Counting allocator: malloc family interposed (forwarding to the next
// definition, glibc's), global operator new/delete on top of it. The
// executable exports these (ENABLE_EXPORTS), so dlopen'ed plugins use them too.
extern "C" void lps_bench_alloc_trap();
namespace {
std::atomic<uint64_t> g_mallocs{0};
std::atomic<uint64_t> g_news{0};
std::atomic<bool> g_trap{false};

using MallocFn = void* (*)(size_t);
using FreeFn = void (*)(void*);
using CallocFn = void* (*)(size_t, size_t);
using ReallocFn = void* (*)(void*, size_t);
MallocFn real_malloc = nullptr;
FreeFn real_free = nullptr;
CallocFn real_calloc = nullptr;
ReallocFn real_realloc = nullptr;
bool g_resolving = false;
alignas(64) char g_boot[16384];  // serves allocations made by dlsym while resolving
size_t g_boot_used = 0;

bool InBoot(const void* p) {
  return static_cast<const char*>(p) >= g_boot && static_cast<const char*>(p) < g_boot + sizeof g_boot;
}
void* BootAlloc(size_t n) {
  n = (n + 63) & ~size_t{63};
  if (g_boot_used + n > sizeof g_boot) return nullptr;
  void* p = g_boot + g_boot_used;
  g_boot_used += n;
  return p;
}
void Resolve() {
  g_resolving = true;
  real_malloc = reinterpret_cast<MallocFn>(dlsym(RTLD_NEXT, "malloc"));
  real_free = reinterpret_cast<FreeFn>(dlsym(RTLD_NEXT, "free"));
  real_calloc = reinterpret_cast<CallocFn>(dlsym(RTLD_NEXT, "calloc"));
  real_realloc = reinterpret_cast<ReallocFn>(dlsym(RTLD_NEXT, "realloc"));
  g_resolving = false;
}
inline void Count() {
  g_mallocs.fetch_add(1, std::memory_order_relaxed);
  if (g_trap.load(std::memory_order_relaxed)) lps_bench_alloc_trap();
}
uint64_t Mallocs() { return g_mallocs.load(std::memory_order_relaxed); }
uint64_t News() { return g_news.load(std::memory_order_relaxed); }
bool TrapEnabled() {
  const char* e = std::getenv("LPS_BENCH_ALLOC_TRAP");
  return e && *e && *e != '0';
}
}  // namespace

extern "C" __attribute__((noinline, visibility("default"))) void lps_bench_alloc_trap() {
  asm volatile("" ::: "memory");
}

extern "C" {
void* malloc(size_t n) {
  if (!real_malloc) {
    if (g_resolving) return BootAlloc(n);
    Resolve();
  }
  Count();
  return real_malloc(n);
}
void free(void* p) {
  if (!p || InBoot(p)) return;
  if (!real_free) Resolve();
  real_free(p);
}
void* calloc(size_t a, size_t b) {
  if (!real_calloc) {
    if (g_resolving) return BootAlloc(a * b);  // static buffer is zeroed and never reused
    Resolve();
  }
  Count();
  return real_calloc(a, b);
}
void* realloc(void* p, size_t n) {
  if (InBoot(p)) {
    void* q = malloc(n);
    if (q) std::memcpy(q, p, std::min(n, static_cast<size_t>(g_boot + sizeof g_boot - static_cast<char*>(p))));
    return q;
  }
  if (!real_realloc) Resolve();
  Count();
  return real_realloc(p, n);
}
}  // extern "C"

static void* CountedNew(std::size_t n) {
  g_news.fetch_add(1, std::memory_order_relaxed);
  void* p = std::malloc(n ? n : 1);
  if (!p) throw std::bad_alloc();
  return p;
}
void* operator new(std::size_t n) { return CountedNew(n); }
void* operator new[](std::size_t n) { return CountedNew(n); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
  g_news.fetch_add(1, std::memory_order_relaxed);
  return std::malloc(n ? n : 1);
}
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept {
  g_news.fetch_add(1, std::memory_order_relaxed);
  return std::malloc(n ? n : 1);
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
// Over-aligned new: posix_memalign (not counted by the malloc interposer), counted here.
static void* CountedAlignedNew(std::size_t n, std::align_val_t al) {
  g_news.fetch_add(1, std::memory_order_relaxed);
  Count();
  void* p = nullptr;
  if (posix_memalign(&p, std::max(sizeof(void*), static_cast<size_t>(al)), n ? n : 1) != 0) throw std::bad_alloc();
  return p;
}
void* operator new(std::size_t n, std::align_val_t al) { return CountedAlignedNew(n, al); }
void* operator new[](std::size_t n, std::align_val_t al) { return CountedAlignedNew(n, al); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }

// ---------------------------------------------------------------------------
namespace {

using namespace lps;

constexpr uint64_t kLandmarkSeed = 20260601;
constexpr uint64_t kPoseSeed = 7;
constexpr int kExtraLandmarks = 60;
constexpr int kRevs = 256;
constexpr double kPlanarHeight = 1.2;
constexpr double kSuccessM = 0.01;
const int kReceivers[] = {3, 6, 12, 24};
const char* const kExpectedPlugins[] = {"closed_form_3pt", "linear_lsq", "penalty_lm",
                                        "ipopt_so3",       "ml_refine",  "bearing_svd"};

struct Rev {
  std::vector<Observation> obs;
  std::vector<TimingHit> hits;
  Pose truth, prior;
  double t = 0;  // strobe time, s (trajectory scenarios)
};

struct Scenario {
  TransmitterCalibration cal;
  const LandmarkMap* map = nullptr;
  std::vector<Rev> revs;
};

struct Globals {
  Config cfg;
  LandmarkMap pool;
  PluginHost host;
  std::vector<std::string> extra_opts, extra_chains;
  std::vector<std::unique_ptr<Solver>> solvers;
  std::vector<std::unique_ptr<Pipeline>> pipelines;
  std::map<std::string, std::unique_ptr<Scenario>> scenarios;
};
Globals* G = nullptr;

LandmarkMap MakePool(const LandmarkMap& ref) {
  LandmarkMap pool;
  int next_id = 1;
  for (const Landmark& l : ref.all()) {
    pool.Add(l);
    next_id = std::max(next_id, l.id + 1);
  }
  std::mt19937_64 rng(kLandmarkSeed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double len[4] = {6, 6, 8, 8};  // walls x = 0, x = 8, y = 0, y = 6
  for (int k = 0; k < kExtraLandmarks; ++k) {
    double w = u(rng) * 28.0;
    int wall = 0;
    while (wall < 3 && w >= len[wall]) w -= len[wall++];
    const double s = u(rng) * len[wall];
    const double z = 0.2 + 2.3 * u(rng);
    Vec3 p;
    switch (wall) {
      case 0: p = {0.0, s, z}; break;
      case 1: p = {8.0, s, z}; break;
      case 2: p = {s, 0.0, z}; break;
      default: p = {s, 6.0, z}; break;
    }
    pool.Add({next_id++, p});
  }
  return pool;
}

Pose Perturb(const Pose& p, std::mt19937_64& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  Vec3 dt(g(rng), g(rng), g(rng)), ax(g(rng), g(rng), g(rng));
  Pose q;
  q.T = p.T + 0.05 * dt.normalized();
  q.C = Eigen::AngleAxisd(1.0 * kDeg, ax.normalized()).toRotationMatrix() * p.C;
  return q;
}

// Takes the first n hits (by receiver id) of a simulated revolution; false if fewer are visible.
bool FillRev(const SimRevolution& sr, const TransmitterCalibration& cal, const LandmarkMap& map, int n, Rev* r) {
  if (static_cast<int>(sr.hits.size()) < n) return false;
  r->hits.assign(sr.hits.begin(), sr.hits.begin() + n);
  r->obs.clear();
  std::string err;
  for (const TimingHit& h : r->hits) {
    Observation o;
    o.receiver_id = h.receiver_id;
    o.landmark = map.Find(h.receiver_id)->p;
    if (!TimingToAngles(h, cal.omega, &o.theta[0], &o.theta[1], &err)) return false;
    r->obs.push_back(o);
  }
  r->truth = sr.truth;
  return true;
}

// Static revolutions at random poses (planar: yaw only, fixed height).
std::unique_ptr<Scenario> MakeStatic(int n, bool planar) {
  auto sc = std::make_unique<Scenario>();
  sc->cal = G->cfg.transmitters.at(0).calib;
  if (planar) sc->cal.height = kPlanarHeight;
  sc->map = &G->pool;
  std::mt19937_64 rng(kPoseSeed * 1000 + n + (planar ? 500 : 0));
  SimOptions so;
  so.sigma = 2 * kArcsec;
  so.freeze_pose = true;
  so.seed = 11 * n + (planar ? 1 : 0);
  so.revolution_spacing_s = 10.0;
  Simulator sim(sc->cal, G->pool, so);
  int64_t sweep = 0;
  for (int tries = 0; static_cast<int>(sc->revs.size()) < kRevs && tries < 100 * kRevs; ++tries) {
    Pose p = RandomPose(rng, Volume(), planar ? 0.0 : 10 * kDeg);
    if (planar) p.T.z() = kPlanarHeight;
    const SimRevolution sr = sim.Revolution(sweep, so.start_ns + sweep * 10'000'000'000LL, [&](double) { return p; });
    ++sweep;
    Rev r;
    if (!FillRev(sr, sc->cal, G->pool, n, &r)) continue;
    r.prior = Perturb(r.truth, rng);
    sc->revs.push_back(std::move(r));
  }
  return sc;
}

// Consecutive revolutions of a moving transmitter (motion within each revolution).
std::unique_ptr<Scenario> MakeTrajectory(int n, bool frozen) {
  auto sc = std::make_unique<Scenario>();
  sc->cal = G->cfg.transmitters.at(0).calib;
  sc->map = &G->pool;
  SimOptions so;
  so.sigma = 2 * kArcsec;
  so.seed = 1000 + n;
  so.freeze_pose = frozen;
  Simulator sim(sc->cal, G->pool, so);
  const CircleWeave traj;  // the project's standard path: 0.2 m/s, yaw rate up to 0.5 rad/s
  const auto revs = sim.Run(traj, kRevs);
  for (const auto& sr : revs) {
    Rev r;
    if (!FillRev(sr, sc->cal, G->pool, n, &r)) continue;
    r.t = static_cast<double>(sr.t0 - so.start_ns) * 1e-9;
    r.prior = r.truth;
    sc->revs.push_back(std::move(r));
  }
  return sc;
}

const Scenario* GetScenario(const std::string& kind, int n) {
  const std::string key = kind + std::to_string(n);
  auto& s = G->scenarios[key];
  if (!s) {
    if (kind == "moving" || kind == "frozen")
      s = MakeTrajectory(n, kind == "frozen");
    else
      s = MakeStatic(n, kind == "planar");
  }
  return s.get();
}

struct Tally {
  int64_t ok = 0, iters = 0, n = 0, flagged = 0;
  double se = 0;
  void Add(const SolveResult& r, const Pose& truth) {
    ++n;
    iters += r.iterations;
    flagged += r.status == SolveStatus::HIGH_RESIDUAL;
    if (HasPose(r.status)) {
      const double e = (r.pose.T - truth.T).norm();
      if (e < kSuccessM) ++ok, se += e * e;
    }
  }
};

struct AllocWindow {
  uint64_t m0, n0;
  AllocWindow() {
    if (TrapEnabled()) g_trap = true;
    m0 = Mallocs();
    n0 = News();
  }
  void Report(benchmark::State& st, int64_t solves) {
    g_trap = false;
    const double d = solves > 0 ? static_cast<double>(solves) : 1.0;
    st.counters["allocs"] = static_cast<double>(Mallocs() - m0) / d;
    st.counters["news"] = static_cast<double>(News() - n0) / d;
  }
};

void ReportTally(benchmark::State& st, const Tally& t) {
  st.counters["success"] = t.n ? static_cast<double>(t.ok) / t.n : 0;
  st.counters["iters"] = t.n ? static_cast<double>(t.iters) / t.n : 0;
  st.counters["pos_err_mm"] = t.ok ? 1e3 * std::sqrt(t.se / t.ok) : 0;
  st.counters["high_residual"] = t.n ? static_cast<double>(t.flagged) / t.n : 0;
}

void BM_Solve(benchmark::State& st, Solver* solver, const Scenario* sc) {
  if (sc->revs.empty()) {
    st.SkipWithError("no revolution with enough visible receivers");
    return;
  }
  SolveResult r;
  r.message.reserve(1024);
  SolveInput in;
  in.calib = &sc->cal;
  in.landmarks = sc->map;
  in.omega = sc->cal.omega;
  auto set = [&](const Rev& rv) {
    in.obs = rv.obs.data();
    in.num_obs = static_cast<int>(rv.obs.size());
    in.prior = &rv.prior;
  };
  for (const Rev& rv : sc->revs) set(rv), solver->Solve(in, &r);  // warm-up
  Tally t;
  size_t i = 0;
  AllocWindow aw;
  for (auto _ : st) {
    const Rev& rv = sc->revs[i];
    if (++i == sc->revs.size()) i = 0;
    set(rv);
    solver->Solve(in, &r);
    benchmark::DoNotOptimize(r.pose);
    t.Add(r, rv.truth);
  }
  aw.Report(st, st.iterations());
  ReportTally(st, t);
  st.counters["receivers"] = static_cast<double>(sc->revs[0].obs.size());
}

// The chain through lps::Pipeline with its own tracking. Back to back
// (Pipeline/...), or at the sweep rate (PipelineAtRate/...): the thread then
// sleeps one sweep period (1/rev_per_s) before each revolution, as the node's
// solving thread does, so each solve starts with whatever the idle period
// left in the caches, TLB and branch predictors; manual time, only the solve
// is timed. With `warm` (PipelineAtRate/.../prewarmed_1ms), 1 ms before each
// revolution a second pipeline of the same chain solves the previous
// revolution: how much of the at-rate cost is cold code and data (the node
// does not do this; bench/README.md).
void BM_Pipeline(benchmark::State& st, Pipeline* pl, const Scenario* sc, bool at_rate, Pipeline* warm = nullptr) {
  if (sc->revs.empty()) {
    st.SkipWithError("no revolution with enough visible receivers");
    return;
  }
  SolveResult r;
  r.message.reserve(1024);
  std::string stages;
  stages.reserve(256);
  pl->ResetTracking();
  for (const Rev& rv : sc->revs)
    pl->Solve(rv.obs.data(), static_cast<int>(rv.obs.size()), sc->cal.omega, rv.t, &r, &stages);
  Tally t;
  size_t i = 0;
  double t_off = 0;
  const double span = sc->revs.back().t + sc->cal.PeriodSeconds();
  const auto period = std::chrono::duration<double>(sc->cal.PeriodSeconds());
  const bool spin = std::getenv("LPS_BENCH_SPIN") != nullptr;  // experiment: busy-wait instead of sleeping
  constexpr auto kWarmLead = std::chrono::milliseconds(1);
  SolveResult wr;
  wr.message.reserve(1024);
  std::string wstages;
  wstages.reserve(256);
  size_t prev = sc->revs.size() - 1;
  pl->ResetTracking();
  AllocWindow aw;
  for (auto _ : st) {
    const Rev& rv = sc->revs[i];
    if (++i == sc->revs.size()) {
      i = 0;
      t_off += span + 1.0;  // the trajectory restarts: let tracking expire
    }
    if (at_rate) {
      if (spin) {
        const auto until = std::chrono::steady_clock::now() + period;
        while (std::chrono::steady_clock::now() < until) {
        }
      } else if (warm) {
        std::this_thread::sleep_for(period - kWarmLead);
        const Rev& pv = sc->revs[prev];
        warm->ResetTracking();
        warm->Solve(pv.obs.data(), static_cast<int>(pv.obs.size()), sc->cal.omega, pv.t, &wr, &wstages);
        std::this_thread::sleep_for(kWarmLead);
      } else {
        std::this_thread::sleep_for(period);
      }
    }
    prev = static_cast<size_t>(&rv - sc->revs.data());
    const auto t0 = std::chrono::steady_clock::now();
    pl->Solve(rv.obs.data(), static_cast<int>(rv.obs.size()), sc->cal.omega, rv.t + t_off, &r, &stages);
    if (at_rate) st.SetIterationTime(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    benchmark::DoNotOptimize(r.pose);
    t.Add(r, rv.truth);
  }
  if (!at_rate) aw.Report(st, st.iterations());
  ReportTally(st, t);
}

// lps::Tracker alone, one revolution per iteration (predict + gated iterated
// EKF update, default options) on consecutive revolutions of the moving
// path. A new track is started from the truth when the trajectory restarts
// (one Initialize per kRevs revolutions, counted in `inits`).
void BM_Tracker(benchmark::State& st, const Scenario* sc) {
  if (sc->revs.empty()) {
    st.SkipWithError("no revolution with enough visible receivers");
    return;
  }
  Tracker tr{TrackerOptions()};
  SolveResult r;
  r.message.reserve(1024);
  SolveInput in;
  in.calib = &sc->cal;
  in.landmarks = sc->map;
  in.omega = sc->cal.omega;
  double t_off = 0;
  const double span = sc->revs.back().t + sc->cal.PeriodSeconds();
  auto step = [&](const Rev& rv) {
    in.obs = rv.obs.data();
    in.num_obs = static_cast<int>(rv.obs.size());
    const double t = rv.t + t_off;
    if (tr.NeedsSeed(t) || tr.Update(in, t, &r) == Tracker::Outcome::kLost) {
      tr.Initialize(in, t, rv.truth, nullptr, &r);
      return true;
    }
    return false;
  };
  for (const Rev& rv : sc->revs) step(rv);  // warm-up
  t_off += span + 1.0;
  Tally t;
  int64_t inits = 0, rejected = 0, manoeuvres = 0;
  size_t i = 0;
  AllocWindow aw;
  for (auto _ : st) {
    const Rev& rv = sc->revs[i];
    if (++i == sc->revs.size()) {
      i = 0;
      t_off += span + 1.0;
    }
    inits += step(rv);
    benchmark::DoNotOptimize(r.pose);
    t.Add(r, rv.truth);
    rejected += r.hits_rejected;
    manoeuvres += r.manoeuvre;
  }
  aw.Report(st, st.iterations());
  ReportTally(st, t);
  const double d = st.iterations() > 0 ? static_cast<double>(st.iterations()) : 1.0;
  st.counters["inits"] = static_cast<double>(inits) / d;
  st.counters["rejected"] = static_cast<double>(rejected) / d;
  st.counters["manoeuvres"] = static_cast<double>(manoeuvres) / d;
  st.counters["receivers"] = static_cast<double>(sc->revs[0].obs.size());
}

// The node's own path per revolution, without DDS (no per-sample
// allocation): NodeCore::OnTiming -> validation -> dispatch -> the default
// tracker -> PoseOut -> the sink, for the first transmitter of the
// configuration, moving at 0.5 m/s (SimSource). Inline: solved on the calling
// thread. Pool: handed to a pool thread; each iteration waits for its pose,
// so the time includes the hand-off and the wake-up. allocs/news: per
// revolution, every thread of the process, after 300 revolutions of warm-up.
struct CountingSink : lps::node::PoseSink {
  std::atomic<uint64_t> n{0}, ok{0};
  void Publish(const lps::node::PoseOut& p) override {
    ok.fetch_add(p.status == SolveStatus::OK, std::memory_order_relaxed);
    n.fetch_add(1, std::memory_order_release);
  }
};

void BM_NodeRevolution(benchmark::State& st, std::string dispatch) {
  using namespace lps::node;
  constexpr int kWarm = 300;
  Config cfg = G->cfg;
  cfg.transmitters.resize(1);
  cfg.node = cfg.node ? YAML::Clone(cfg.node) : YAML::Node(YAML::NodeType::Map);
  cfg.node["dispatch"] = dispatch;
  cfg.node["prewarm_lead_s"] = 0;
  cfg.node["timing_deadline_s"] = 0;  // offline: faster than real time
  cfg.node["max_rate_factor"] = 0;
  cfg.node["log_level"] = "warn";
  CountingSink sink;
  NodeCore core(&sink);
  std::string err;
  if (!core.Start(cfg, &err)) {
    st.SkipWithError(("NodeCore: " + err).c_str());
    return;
  }
  SimSourceOptions so;
  so.speed = 0.5;
  SimSource src(cfg, {}, so);
  const int64_t n = st.max_iterations;
  std::vector<TimingSample> revs(static_cast<size_t>(kWarm + n));
  for (auto& t : revs) {
    const SimRevolution r = src.Next(0);
    t.transmitter_id = r.transmitter_id;
    t.sweep = r.sweep;
    t.hits = r.hits;
  }
  size_t i = 0;
  auto one = [&] {
    core.OnTiming(revs[i++]);
    while (sink.n.load(std::memory_order_acquire) < i) std::this_thread::yield();
  };
  for (int k = 0; k < kWarm; ++k) one();
  const uint64_t ok0 = sink.ok;
  AllocWindow aw;
  for (auto _ : st) one();
  aw.Report(st, st.iterations());
  st.counters["ok"] = static_cast<double>(sink.ok - ok0) / static_cast<double>(std::max<int64_t>(1, st.iterations()));
  core.Stop();
}

// Forward model: both hit angles of every receiver of a revolution (ToBody + HitAngles).
void BM_HitAngles(benchmark::State& st, const Scenario* sc) {
  size_t i = 0;
  int64_t hits = 0;
  AllocWindow aw;
  for (auto _ : st) {
    const Rev& rv = sc->revs[i];
    if (++i == sc->revs.size()) i = 0;
    for (const Observation& o : rv.obs) {
      auto a = HitAngles(sc->cal, rv.truth.ToBody(o.landmark));
      benchmark::DoNotOptimize(a);
    }
    hits += static_cast<int64_t>(rv.obs.size());
  }
  aw.Report(st, st.iterations());
  st.SetItemsProcessed(hits);
}

// Timing -> angle conversion of a revolution: OmegaEstimator + TimingToAngles per receiver.
void BM_TimingToAngles(benchmark::State& st, const Scenario* sc) {
  OmegaEstimator est(sc->cal.omega, sc->cal.omega_tolerance);
  std::string err;
  err.reserve(256);
  Observation obs[64];
  size_t i = 0;
  int64_t hits = 0;
  AllocWindow aw;
  for (auto _ : st) {
    const Rev& rv = sc->revs[i];
    if (++i == sc->revs.size()) i = 0;
    const double w = est.Update(rv.hits[0].t0);
    int k = 0;
    for (const TimingHit& h : rv.hits) {
      TimingToAngles(h, w, &obs[k].theta[0], &obs[k].theta[1], &err);
      ++k;
    }
    benchmark::DoNotOptimize(obs);
    hits += k;
  }
  aw.Report(st, st.iterations());
  st.SetItemsProcessed(hits);
}

// The common solver epilogue (residuals + a priori covariance) at the truth.
void BM_FinalizeResult(benchmark::State& st, const Scenario* sc) {
  SolveResult r;
  SolveInput in;
  in.calib = &sc->cal;
  in.landmarks = sc->map;
  in.omega = sc->cal.omega;
  size_t i = 0;
  AllocWindow aw;
  for (auto _ : st) {
    const Rev& rv = sc->revs[i];
    if (++i == sc->revs.size()) i = 0;
    in.obs = rv.obs.data();
    in.num_obs = static_cast<int>(rv.obs.size());
    r.pose = rv.truth;
    FinalizeResult(in, &r);
    benchmark::DoNotOptimize(r.covariance);
  }
  aw.Report(st, st.iterations());
}

std::string CpuModel() {
  std::ifstream f("/proc/cpuinfo");
  std::string line;
  int n = 0;
  std::string model;
  while (std::getline(f, line)) {
    if (line.rfind("model name", 0) == 0 && model.empty()) model = line.substr(line.find(':') + 2);
    if (line.rfind("processor", 0) == 0) ++n;
  }
  return model + " x" + std::to_string(n);
}

std::vector<std::string> Split(const std::string& s, char c) {
  std::vector<std::string> v;
  size_t a = 0;
  for (size_t b; (b = s.find(c, a)) != std::string::npos; a = b + 1) v.push_back(s.substr(a, b - a));
  v.push_back(s.substr(a));
  return v;
}

SolverOptions OptionsFor(const std::string& name) {
  const TransmitterConfig& tx = G->cfg.transmitters.at(0);
  auto it = tx.solver_options.find(name);
  SolverOptions o = it != tx.solver_options.end() ? it->second : SolverOptions(name);
  for (const auto& e : G->extra_opts) {  // SOLVER.KEY=VALUE
    const size_t dot = e.find('.'), eq = e.find('=');
    if (dot == std::string::npos || eq == std::string::npos || eq < dot) continue;
    if (e.substr(0, dot) == name) o.Set(e.substr(dot + 1, eq - dot - 1), e.substr(eq + 1));
  }
  return o;
}

int Setup(int* argc, char** argv) {
  G = new Globals();
  std::string plugin_dir, config;
  int out = 1;
  for (int i = 1; i < *argc; ++i) {
    const std::string a = argv[i];
    auto val = [&](const char* k) -> const char* {
      const size_t n = std::strlen(k);
      return a.compare(0, n, k) == 0 ? argv[i] + n : nullptr;
    };
    if (const char* v = val("--lps_plugin_dir=")) plugin_dir = v;
    else if (const char* v2 = val("--lps_config=")) config = v2;
    else if (const char* v3 = val("--lps_opt=")) G->extra_opts.push_back(v3);
    else if (const char* v4 = val("--lps_chain=")) G->extra_chains.push_back(v4);
    else argv[out++] = argv[i];
  }
  *argc = out;
  try {
    G->cfg = LoadConfig(config.empty() ? DefaultConfigPath() : config);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lps_bench_micro: %s\n", e.what());
    return 2;
  }
  G->pool = MakePool(G->cfg.landmarks);
  std::string err;
  if (plugin_dir.empty()) plugin_dir = G->cfg.plugin_dir.empty() ? PluginHost::DefaultPluginDir() : G->cfg.plugin_dir;
  if (!G->host.LoadDirectory(plugin_dir, &err)) std::fprintf(stderr, "lps_bench_micro: plugins: %s\n", err.c_str());

  std::string missing;
  for (const char* p : kExpectedPlugins)
    if (!G->host.Find(p)) missing += (missing.empty() ? "" : ",") + std::string(p);
  std::fprintf(stderr, "lps_bench_micro: plugins in %s: %s; missing: %s\n", plugin_dir.c_str(),
               G->host.AvailableList().c_str(), missing.empty() ? "(none)" : missing.c_str());
  benchmark::AddCustomContext("lps_cpu", CpuModel());
  benchmark::AddCustomContext("lps_plugins", G->host.AvailableList());
  benchmark::AddCustomContext("lps_missing_plugins", missing.empty() ? "(none)" : missing);
  std::string needs;
  for (const std::string& name : G->host.Available())
    needs += (needs.empty() ? "" : "; ") + name + ": " + G->host.NeedsString(name);
  benchmark::AddCustomContext("lps_solver_needs", needs);
  benchmark::AddCustomContext("lps_scenario",
                              "sigma 2 arcsec; receivers = first N visible of 6 reference + 60 wall landmarks "
                              "(seed " + std::to_string(kLandmarkSeed) +
                                  "); prior = truth + 5 cm + 1 deg; chains on CircleWeave 0.2 m/s");

  for (int n : kReceivers) {
    const Scenario* sc = GetScenario("static", n);
    benchmark::RegisterBenchmark(("HitAngles/" + std::to_string(n)).c_str(), BM_HitAngles, sc);
    benchmark::RegisterBenchmark(("TimingToAngles/" + std::to_string(n)).c_str(), BM_TimingToAngles, sc);
    benchmark::RegisterBenchmark(("FinalizeResult/" + std::to_string(n)).c_str(), BM_FinalizeResult, sc);
    if (n == 6) {
      for (const char* d : {"inline", "pool"})
        benchmark::RegisterBenchmark((std::string("NodeRevolution/") + d).c_str(), BM_NodeRevolution, std::string(d))
            ->Iterations(3000)
            ->Unit(benchmark::kMicrosecond);
    }
    benchmark::RegisterBenchmark(("Tracker/moving/" + std::to_string(n)).c_str(), BM_Tracker,
                                 GetScenario("moving", n))
        ->Unit(benchmark::kMicrosecond);
  }
  // Solvers with paper variants are timed per variant (option -> values); the rest with their options.
  const std::map<std::string, std::pair<std::string, std::vector<std::string>>> variants = {
      {"bearing_svd", {"variant", {"initial", "bounded", "scaled", "weighted"}}}};
  for (const std::string& name : G->host.Available()) {
    std::vector<std::pair<std::string, SolverOptions>> configs;  // label, options
    auto v = variants.find(name);
    if (v != variants.end()) {
      for (const auto& value : v->second.second) {
        SolverOptions o = OptionsFor(name);
        if (o.Has(v->second.first)) continue;  // fixed by --lps_opt or the configuration
        o.Set(v->second.first, value);
        configs.emplace_back(name + ":" + value, o);
      }
    }
    if (configs.empty()) configs.emplace_back(name, OptionsFor(name));
    for (const auto& [label, opts] : configs) {
      auto s = G->host.Create(name, opts, &err);
      if (!s) {
        std::fprintf(stderr, "lps_bench_micro: cannot create %s: %s\n", label.c_str(), err.c_str());
        continue;
      }
      Solver* solver = s.get();
      G->solvers.push_back(std::move(s));
      // What the solver needs, as its plugin declares it (every solver gets a
      // prior here, so needs_prior is always met): planar-only solvers get the
      // planar scenarios. Counts below min_receivers are still timed (the
      // INSUFFICIENT_RECEIVERS path; success 0).
      const SolverNeeds& needs = *G->host.Needs(name);
      for (int n : kReceivers) {
        const Scenario* sc = GetScenario(needs.planar_only ? "planar" : "static", n);
        benchmark::RegisterBenchmark(("Solve/" + label + "/" + std::to_string(n)).c_str(), BM_Solve, solver, sc)
            ->Unit(benchmark::kMicrosecond);
      }
    }
  }
  // Chains: the configured default, closed_form_3pt>ml_refine, and any --lps_chain.
  std::vector<std::vector<std::string>> chains;
  auto add_chain = [&](const std::vector<std::string>& c) {
    for (const auto& x : chains)
      if (x == c) return;
    for (const auto& s : c)
      if (!G->host.Find(s)) {
        std::fprintf(stderr, "lps_bench_micro: chain skipped, solver %s missing\n", s.c_str());
        return;
      }
    chains.push_back(c);
  };
  add_chain(G->cfg.transmitters.at(0).chain);
  add_chain({"closed_form_3pt", "ml_refine"});
  for (const auto& c : G->extra_chains) add_chain(Split(c, '>'));
  for (const auto& c : chains) {
    TransmitterConfig tx = G->cfg.transmitters.at(0);
    tx.chain = c;
    Config cfg = G->cfg;
    cfg.landmarks = G->pool;
    cfg.tracking.estimator = TrackingOptions::Estimator::kChain;  // the chain on every revolution (Tracker/... above)
    auto pl = Pipeline::Create(G->host, tx, cfg, &err);
    if (!pl) {
      std::fprintf(stderr, "lps_bench_micro: chain: %s\n", err.c_str());
      continue;
    }
    Pipeline* p = pl.get();
    G->pipelines.push_back(std::move(pl));
    for (const char* kind : {"frozen", "moving"})
      for (int n : kReceivers) {
        const Scenario* sc = GetScenario(kind, n);
        benchmark::RegisterBenchmark(
            ("Pipeline/" + p->ChainString() + "/" + kind + "/" + std::to_string(n)).c_str(), BM_Pipeline, p, sc,
            false, nullptr)
            ->Unit(benchmark::kMicrosecond);
      }
    // At the sweep rate (sleeping a period between solves): 6 receivers, moving.
    benchmark::RegisterBenchmark(("PipelineAtRate/" + p->ChainString() + "/moving/6").c_str(), BM_Pipeline, p,
                                 GetScenario("moving", 6), true, nullptr)
        ->Unit(benchmark::kMicrosecond)
        ->UseManualTime()
        ->Iterations(90);
    // The same with a warm-up solve 1 ms before each revolution (by a twin pipeline).
    if (auto twin = Pipeline::Create(G->host, tx, cfg, &err)) {
      Pipeline* t = twin.get();
      G->pipelines.push_back(std::move(twin));
      benchmark::RegisterBenchmark(("PipelineAtRate/" + p->ChainString() + "/moving/6/prewarmed_1ms").c_str(),
                                   BM_Pipeline, p, GetScenario("moving", 6), true, t)
          ->Unit(benchmark::kMicrosecond)
          ->UseManualTime()
          ->Iterations(90);
    }
  }
  // The default estimator (the tracker, seeded by the configured chain) through lps::Pipeline.
  {
    TransmitterConfig tx = G->cfg.transmitters.at(0);
    Config cfg = G->cfg;
    cfg.landmarks = G->pool;
    cfg.tracking.estimator = TrackingOptions::Estimator::kTracker;
    if (auto pl = Pipeline::Create(G->host, tx, cfg, &err)) {
      Pipeline* p = pl.get();
      G->pipelines.push_back(std::move(pl));
      for (int n : kReceivers)
        benchmark::RegisterBenchmark(("Pipeline/tracker/moving/" + std::to_string(n)).c_str(), BM_Pipeline, p,
                                     GetScenario("moving", n), false, nullptr)
            ->Unit(benchmark::kMicrosecond);
    } else {
      std::fprintf(stderr, "lps_bench_micro: tracker: %s\n", err.c_str());
    }
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (int rc = Setup(&argc, argv)) return rc;
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
