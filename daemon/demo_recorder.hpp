// The demo's artefacts (daemon.output_folder): an annotated video of both cameras (iso-distance contours of the
// active field set's protective and warning distances, the tracks with their ids and conservative distances, the
// commanded state) and, at the end, a plot of the minimum distance over time with the commanded state as coloured
// bands, plus the same series as CSV.
//
// Off the frame path: the pipeline thread only copies the two images and a few numbers into a preallocated slot
// (no allocation, no I/O, never waits: without a free slot the pair is skipped and counted); a writer thread of
// its own draws, encodes and writes.
#pragma once

#include <array>
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>

#include "core/clock.hpp"
#include "core/expected.hpp"
#include "core/fixed_vector.hpp"
#include "daemon/annotate.hpp"
#include "daemon/spsc_ring.hpp"
#include "safety/decision.hpp"
#include "safety/person_chain.hpp"
#include "vision/camera_rig.hpp"

namespace safetyd::daemon {

namespace demo_detail {
struct Box {
  cv::Rect box;
  std::int32_t id = -1;
  float distance_m = -1.f;  // conservative lower bound, < 0 when this track is not a located person
  bool confirmed = false;
};
struct Slot {
  MonoTime t{};
  std::array<cv::Mat3b, 2> images;
  std::array<FixedVector<Box, 32>, 2> boxes;
  safety::Decision decision;
};
struct Sample {
  double t_s;
  double distance_m;  // < 0: nobody
  safety::SafetyState state;
};

}  // namespace demo_detail

class DemoRecorder {
 public:
  // `zones`: per field set. Opens folder/cameras.avi (MJPG) and starts the writer thread.
  [[nodiscard]] static Expected<std::unique_ptr<DemoRecorder>, std::string> open(
      const std::string& folder, const vision::StereoRig& rig, double fps, std::vector<DemoZones> zones,
      safety::BaseFootprint base);
  ~DemoRecorder();  // drains, writes distance.png and distance.csv, joins
  DemoRecorder(const DemoRecorder&) = delete;
  DemoRecorder& operator=(const DemoRecorder&) = delete;

  // Pipeline thread. Never blocks or allocates once the slots have their size (the first offer sizes them).
  void offer(const cv::Mat& img0, const cv::Mat& img1, const safety::PersonChain& chain,
             const safety::Decision& decision, MonoTime t) noexcept;

  [[nodiscard]] std::uint64_t skipped() const noexcept { return skipped_.load(std::memory_order_relaxed); }
  [[nodiscard]] const std::string& folder() const noexcept { return folder_; }

 private:
  DemoRecorder() = default;
  void run();
  void draw(demo_detail::Slot& s, cv::Mat3b& canvas);

  std::string folder_;
  vision::StereoRig rig_;
  double fps_ = 30.0;
  std::vector<DemoZones> zones_;
  safety::BaseFootprint base_;
  std::array<demo_detail::Slot, 4> slots_;
  SpscRing<std::uint8_t, 8> free_;
  SpscRing<std::uint8_t, 8> full_;
  std::atomic<std::uint64_t> skipped_{0};
  std::atomic<bool> stop_{false};
  std::mutex m_;
  std::condition_variable cv_;
  std::thread writer_;
  std::unique_ptr<cv::VideoWriter> video_;
  std::vector<demo_detail::Sample> samples_;  // the writer thread's
  double next_still_s_ = 0.0;
  bool have_t0_ = false;
  MonoTime t0_{};
};

}  // namespace safetyd::daemon
