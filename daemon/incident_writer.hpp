// Incident clips (daemon.recorder_folder, daemon.recorder_seconds): the last N seconds of both cameras before
// every STOP or FAULT the monitor commands, plus one second after it, written as an annotated video so an incident
// can be looked at afterwards (issue 5, "event recorder").
//
// Frame path (pipeline thread): offer() copies the pair into safety::FrameRecorder's preallocated ring (no
// allocation, no I/O, never waits) and, on a monitor event that starts a STOP or FAULT, triggers a clip. Writer
// thread (its own): draws the field set's zones, the tracks, distances and the commanded state, encodes MJPG, writes
//   <folder>/incident-<UTC time>-<n>/clip.avi, trigger.png, event.txt
// A trigger while the previous clip is still being written is counted (missed_triggers), never waited for.
#pragma once

#include <array>
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <thread>
#include <vector>

#include <opencv2/core.hpp>

#include "core/clock.hpp"
#include "core/expected.hpp"
#include "daemon/annotate.hpp"
#include "safety/events.hpp"
#include "safety/person_chain.hpp"
#include "safety/recorder.hpp"

namespace safetyd::daemon {

struct IncidentConfig {
  std::string folder;          // created if missing; must be writable
  double history_s = 5.0;      // kept before the trigger
  double post_s = 1.0;         // recorded after it
  double fps = 30.0;
  cv::Size size{640, 480};     // the cameras' frame size (BGR)
  // For drawing the active field set's contours (empty zones: none drawn).
  vision::StereoRig rig;
  std::vector<DemoZones> zones;  // per field set
  safety::BaseFootprint base;
};

// Whether `e` starts an incident: a transition into STOP or FAULT from a less severe state, or a newly raised fault.
[[nodiscard]] bool starts_incident(const safety::Event& e) noexcept;

class IncidentWriter {
 public:
  // Allocates the whole ring (history + post + spare pairs) and starts the writer thread.
  [[nodiscard]] static Expected<std::unique_ptr<IncidentWriter>, std::string> open(const IncidentConfig& cfg);
  ~IncidentWriter();  // a clip already handed to the writer is finished; then the thread is joined
  IncidentWriter(const IncidentWriter&) = delete;
  IncidentWriter& operator=(const IncidentWriter&) = delete;

  // Pipeline thread, once per good pair.
  void offer(const cv::Mat& img0, const cv::Mat& img1, const safety::PersonChain& chain,
             const safety::Decision& decision, std::span<const safety::Event> events, MonoTime captured,
             std::array<std::uint64_t, 2> sequence) noexcept;

  [[nodiscard]] std::uint64_t clips_written() const noexcept { return written_.load(std::memory_order_acquire); }
  [[nodiscard]] std::uint64_t write_errors() const noexcept { return errors_.load(std::memory_order_acquire); }
  [[nodiscard]] std::uint64_t missed_triggers() const noexcept { return rec_->missed_triggers(); }
  [[nodiscard]] std::uint64_t dropped_pairs() const noexcept { return rec_->dropped(); }
  [[nodiscard]] std::size_t ring_pairs() const noexcept { return rec_->slot_count(); }
  [[nodiscard]] const std::string& folder() const noexcept { return cfg_.folder; }

 private:
  IncidentWriter() = default;
  void run();
  bool write_clip(const safety::Clip& clip, std::uint64_t n);

  IncidentConfig cfg_;
  std::unique_ptr<safety::FrameRecorder> rec_;
  safety::PairMeta meta_;  // reused per pair
  std::optional<safety::Clip> handed_;  // written by the pipeline thread only while ready_ is false
  std::atomic<bool> ready_{false};
  std::atomic<bool> stop_{false};
  std::atomic<std::uint64_t> written_{0};
  std::atomic<std::uint64_t> errors_{0};
  std::mutex m_;
  std::condition_variable cv_;
  std::thread writer_;
};

}  // namespace safetyd::daemon
