// Hand-off from the DDS listener thread to one worker thread per transmitter
// (issue 5): the listener only copies the sample into a bounded ring of
// preallocated slots; the worker turns timings into angles (OmegaEstimator,
// TimingToAngles), runs the transmitter's Pipeline and publishes the pose.
// When a transmitter falls behind, its oldest queued revolution is dropped
// and counted (HealthRegistry::OnDropped) rather than queued without bound.
// A pipeline swapped in with SetPipeline is used from the next revolution on.
#pragma once

#include <lps/pipeline.h>
#include <lps_node/health.h>
#include <lps_node/sample.h>

#include <chrono>
#include <condition_variable>
#include <map>
#include <memory>
#include <mutex>
#include <thread>

namespace lps::node {

class Dispatcher {
 public:
  Dispatcher(PoseSink* sink, HealthRegistry* health, int queue_depth, int max_hits);
  ~Dispatcher();
  Dispatcher(const Dispatcher&) = delete;
  Dispatcher& operator=(const Dispatcher&) = delete;

  // Set-up (start or reload): installs the pipeline of its transmitter,
  // starting a worker for a new transmitter. Tracking restarts with the new
  // pipeline; the swap happens between two revolutions.
  void SetPipeline(std::unique_ptr<Pipeline> p);
  void Remove(int transmitter_id);
  bool Has(int transmitter_id) const;
  // Chain of the pipeline the next revolution of `id` will use ("" if none).
  std::string ChainOf(int transmitter_id) const;

  // Listener thread: queues a copy of the sample; never blocks on a solve.
  // False when the transmitter has no worker.
  bool Submit(const TimingSample& s);

  // Waits until every queue is empty and no worker is busy (tests, shutdown).
  bool WaitIdle(std::chrono::milliseconds timeout) const;
  // Stops and joins every worker (queued revolutions are discarded).
  void Stop();

 private:
  struct Worker;
  void Run(Worker* w);

  PoseSink* sink_;
  HealthRegistry* health_;
  int depth_, max_hits_;
  mutable std::mutex m_;  // guards workers_ (the map, not the workers' queues)
  std::map<int, std::unique_ptr<Worker>> workers_;
};

}  // namespace lps::node
