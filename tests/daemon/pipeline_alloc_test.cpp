// The daemon's whole per-pair path (SafetyPipeline::step: stereo source read, frame checks, perception x2, stereo,
// distance, monitor, event translation, incident ring) allocates nothing in steady state: the counting operator
// new (tests/support/alloc_counter) and a counting cv::MatAllocator, both restricted to the pipeline thread (the
// simulator's render thread and the incident writer thread are not the frame path). tests/daemon/data/alloc.toml:
// a 30 s scene at 160x120, 10 fps in which a person walks in and stops inside the protective field, unpaced, to
// its end.
#include <unistd.h>

#include <gtest/gtest.h>

#include <atomic>
#include <filesystem>
#include <thread>

#include <opencv2/core.hpp>

#include "config/daemon_config.hpp"
#include "daemon/heartbeat.hpp"
#include "daemon/pipeline_factory.hpp"
#include "tests/support/alloc_counter.hpp"

namespace {

using namespace safetyd;
namespace fs = std::filesystem;

class PipelineThreadMatCounter final : public cv::MatAllocator {
 public:
  explicit PipelineThreadMatCounter(std::thread::id t) : thread_(t) {}
  cv::UMatData* allocate(int dims, const int* sizes, int type, void* data, size_t* step, cv::AccessFlag flags,
                         cv::UMatUsageFlags usage) const override {
    if (std::this_thread::get_id() == thread_) count.fetch_add(1);
    return cv::Mat::getStdAllocator()->allocate(dims, sizes, type, data, step, flags, usage);
  }
  bool allocate(cv::UMatData* u, cv::AccessFlag flags, cv::UMatUsageFlags usage) const override {
    return cv::Mat::getStdAllocator()->allocate(u, flags, usage);
  }
  void deallocate(cv::UMatData* u) const override { cv::Mat::getStdAllocator()->deallocate(u); }
  mutable std::atomic<std::uint64_t> count{0};

 private:
  std::thread::id thread_;
};

// Under the sanitizers (dev: ASan+UBSan, tsan stage) a step runs several times slower than the wall-clock deadlines
// of the config allow, so on a loaded host the scene ends in deadline faults instead of the protective stop the
// test counts. The pipeline then gets a clock that runs this many times slower than the steady clock: every
// deadline and timeout scales with it, the decisions stay those of the scene.
#if defined(__SANITIZE_THREAD__)
constexpr std::int64_t kClockSlowdown = 10;
#elif defined(__SANITIZE_ADDRESS__)
constexpr std::int64_t kClockSlowdown = 4;
#else
constexpr std::int64_t kClockSlowdown = 1;
#endif

class SlowedClock final : public MonotonicClock {
 public:
  [[nodiscard]] MonoTime now() const noexcept override {
    return origin_ + (steady_.now() - origin_) / kClockSlowdown;
  }

 private:
  SteadyClock steady_;
  MonoTime origin_ = steady_.now();
};

TEST(SafetyPipeline, SteadyStateStepDoesNotAllocate) {
  auto loaded = config::load_daemon_config(std::string(SAFETYD_SOURCE_DIR) + "/tests/daemon/data/alloc.toml");
  ASSERT_TRUE(loaded) << loaded.error().to_string();
  config::DaemonConfig cfg = *loaded;
  cfg.cameras.realtime = false;  // every rendered pair, as fast as the pipeline takes them
  cfg.daemon.output_folder.clear();
  const fs::path events = fs::temp_directory_path() / ("safetyd-alloc-" + std::to_string(::getpid()));
  cfg.daemon.recorder_folder = events.string();
  cfg.daemon.recorder_seconds = 2.0;
  SlowedClock clock;
  auto built = daemon::make_pipeline(cfg, clock, nullptr);
  ASSERT_TRUE(built) << built.error();
  daemon::Pipeline& p = **built;
  daemon::Heartbeats beats;

  // Warm-up: the background model's first phase and the first tracks size every lazily sized buffer.
  constexpr int kWarmUp = 40;
  for (int i = 0; i < kWarmUp; ++i) ASSERT_TRUE(p.step(beats)) << "step " << i;

  PipelineThreadMatCounter mats(std::this_thread::get_id());
  cv::MatAllocator* previous = cv::Mat::getDefaultAllocator();
  cv::Mat::setDefaultAllocator(&mats);
  std::uint64_t news = 0;
  int steps = 0, protective = 0, healthy = 0;
  {
    test::AllocationScope scope;
    for (;;) {
      auto r = p.step(beats);
      if (!r) break;  // the scenario ended
      ++steps;
      healthy += r->healthy_pair ? 1 : 0;
      protective += r->decision.cause == safety::Cause::kProtectiveField ? 1 : 0;
    }
    news = scope.count();
  }
  cv::Mat::setDefaultAllocator(previous);
  built->reset();  // joins the render and writer threads
  fs::remove_all(events);

  EXPECT_EQ(news, 0u) << "operator new calls on the pipeline thread over " << steps << " steps";
  EXPECT_EQ(mats.count.load(), 0u) << "cv::Mat allocations on the pipeline thread over " << steps << " steps";
  // The counted stretch is the interesting one: healthy pairs, and the person entering the protective field.
  EXPECT_GT(steps, 100);
  EXPECT_GT(healthy, steps / 2);
  EXPECT_GT(protective, 0);
}

}  // namespace
