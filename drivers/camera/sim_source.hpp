// The simulator as an in-process stereo camera: the demo's default source and the integration tests' source.
// Frames come from sim::Simulator in order; a frozen camera repeats the sequence number of the frame it froze on
// (as a real stuck driver would), a covered camera simply shows what the simulator renders.
#pragma once

#include <array>
#include <atomic>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>

#include "drivers/camera/camera_source.hpp"
#include "drivers/camera/replay_sources.hpp"
#include "sim/simulator.hpp"

namespace safetyd::drivers {

class SimStereoSource final : public StereoSource {
 public:
  // `timing.fps` is ignored: the scenario's frame rate rules. The simulator is borrowed, not owned.
  SimStereoSource(sim::Simulator& simulator, ReplayTiming timing);

  [[nodiscard]] Expected<void, CameraErrc> read(std::array<CameraFrame, 2>& out) override;
  // Truth and label masks of the frame returned last (for evaluation tools and tests; never for decisions).
  [[nodiscard]] const sim::FrameTruth& last_truth() const { return truth_; }
  [[nodiscard]] const std::array<sim::RenderedCamera, 2>& last_render() const { return rendered_; }
  [[nodiscard]] std::int64_t next_frame() const { return next_frame_; }
  // Frames beyond the scenario's duration are end of stream unless `loop` continues the timeline.
  void set_continue_past_end(bool v) { continue_past_end_ = v; }
  // Paced (live) mode: frames skipped because the reader was late, as a live camera drops them.
  [[nodiscard]] std::uint64_t skipped() const { return skipped_; }
  // A scenario "hang" camera fault is active (set by read(); safe to read from another thread).
  [[nodiscard]] bool hanging() const { return hanging_.load(std::memory_order_acquire); }

 private:
  [[nodiscard]] Expected<void, CameraErrc> read_one(std::array<CameraFrame, 2>& out);

  sim::Simulator* sim_;
  ReplayTiming timing_;
  std::array<sim::RenderedCamera, 2> rendered_;
  sim::FrameTruth truth_;
  std::int64_t next_frame_ = 0;
  bool continue_past_end_ = false;
  std::uint64_t skipped_ = 0;
  std::atomic<bool> hanging_{false};
};

// The simulator on its own thread, as a camera delivers frames while the pipeline works on the previous pair: the
// render time no longer adds to the pipeline's. Paced (live) mode hands over the newest pair (older ones are
// dropped, as a live camera drops them); unpaced (evaluation) mode hands over every pair in order and renders at
// most one ahead. The buffers are swapped, never copied or reallocated, once they have their size.
class ThreadedSimStereoSource final : public StereoSource {
 public:
  // `timeout`: read() gives up after this long without a new pair (CameraErrc::kTimeout).
  ThreadedSimStereoSource(sim::Simulator& simulator, ReplayTiming timing, Duration timeout);
  ~ThreadedSimStereoSource() override;
  ThreadedSimStereoSource(const ThreadedSimStereoSource&) = delete;
  ThreadedSimStereoSource& operator=(const ThreadedSimStereoSource&) = delete;

  [[nodiscard]] Expected<void, CameraErrc> read(std::array<CameraFrame, 2>& out) override;
  // The simulator's joint angles for the pair read() returned last (reader's thread only).
  [[nodiscard]] const std::array<double, 7>& last_joints() const { return joints_; }
  // The render thread (the stand-in for the camera hardware), for the composition root's scheduling settings.
  [[nodiscard]] std::thread::native_handle_type render_thread() { return thread_.native_handle(); }

 private:
  void run();

  SimStereoSource inner_;
  bool paced_;
  Duration timeout_;
  std::mutex m_;
  std::condition_variable cv_;
  std::array<CameraFrame, 2> back_{};     // the render thread's
  std::array<CameraFrame, 2> pending_{};  // guarded by m_
  std::array<double, 7> pending_joints_{};
  bool have_pending_ = false;
  std::optional<CameraErrc> error_;
  bool stop_ = false;
  std::array<double, 7> joints_{};  // the reader's
  std::thread thread_;
};

}  // namespace safetyd::drivers
