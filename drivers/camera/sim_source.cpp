#include "drivers/camera/sim_source.hpp"

namespace safetyd::drivers {

SimStereoSource::SimStereoSource(sim::Simulator& simulator, ReplayTiming timing) : sim_(&simulator), timing_(timing) {
  timing_.fps = simulator.fps();
  sim_->allocate(rendered_, truth_);
}

Expected<void, CameraErrc> SimStereoSource::read(std::array<CameraFrame, 2>& out) {
  // A scenario's "stop" camera fault: frames of the window are never delivered, as from a camera that went silent.
  // Paced, each one still waits for its time (replay_time), so the reader sees the silence in real time and its
  // own timeout runs; unpaced, the next pair delivered is the first after the window.
  for (;;) {
    auto r = read_one(out);
    if (!r) return r;
    hanging_.store(truth_.camera_hung[0] || truth_.camera_hung[1], std::memory_order_release);
    if (!truth_.camera_stopped[0] && !truth_.camera_stopped[1]) return r;
  }
}

Expected<void, CameraErrc> SimStereoSource::read_one(std::array<CameraFrame, 2>& out) {
  if (!continue_past_end_ && next_frame_ >= sim_->frame_count()) return unexpected(CameraErrc::kEndOfStream);
  if (timing_.pace && timing_.clock != nullptr) {
    // Live behaviour: a camera delivers the newest frame, it does not queue the ones a slow reader missed. When the
    // reader fell behind the schedule, skip to the frame due now (sequence numbers jump, as a live camera's do).
    const auto since = timing_.clock->now() - timing_.start;
    if (since.count() > 0) {
      const auto due = static_cast<std::int64_t>(static_cast<double>(since.count()) * 1e-9 * timing_.fps * timing_.time_scale);
      if (due > next_frame_) {
        skipped_ += static_cast<std::uint64_t>(due - next_frame_);
        next_frame_ = due;
        if (!continue_past_end_ && next_frame_ >= sim_->frame_count()) return unexpected(CameraErrc::kEndOfStream);
      }
    }
  }
  const std::int64_t frame = next_frame_++;
  sim_->render(frame, rendered_, truth_);
  const MonoTime t = replay_time(timing_, static_cast<std::uint64_t>(frame));
  if (truth_.camera_stopped[0] || truth_.camera_stopped[1]) return {};  // not handed over (read() skips it)
  for (std::size_t i = 0; i < 2; ++i) {
    rendered_[i].image.copyTo(out[i].image);  // no allocation once out[i].image has the size
    out[i].timestamp = t;
    out[i].sequence = static_cast<std::uint64_t>(truth_.content_frame[i]);
  }
  return {};
}

ThreadedSimStereoSource::ThreadedSimStereoSource(sim::Simulator& simulator, ReplayTiming timing, Duration timeout)
    : inner_(simulator, timing), paced_(timing.pace), timeout_(timeout) {
  thread_ = std::thread([this] { run(); });
}

ThreadedSimStereoSource::~ThreadedSimStereoSource() {
  {
    std::lock_guard<std::mutex> lock(m_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void ThreadedSimStereoSource::run() {
  for (;;) {
    const auto r = inner_.read(back_);
    const std::array<double, 7> joints = inner_.last_truth().joint_rad;
    std::unique_lock<std::mutex> lock(m_);
    if (!r) {
      error_ = r.error();
      cv_.notify_all();
      return;
    }
    if (!paced_) cv_.wait(lock, [this] { return !have_pending_ || stop_; });  // evaluation: every pair, in order
    if (stop_) return;  // checked once per rendered pair: the destructor waits at most one render
    std::swap(back_, pending_);  // cv::Mat headers change hands; no pixel is copied
    pending_joints_ = joints;
    have_pending_ = true;
    lock.unlock();
    cv_.notify_all();
  }
}

Expected<void, CameraErrc> ThreadedSimStereoSource::read(std::array<CameraFrame, 2>& out) {
  std::unique_lock<std::mutex> lock(m_);
  // A scenario "hang" fault: the wait does not end at its timeout while the simulated driver is stuck, so the
  // caller's capture stage stalls (what the daemon's watchdog gate must catch), until the first pair after it.
  while (!cv_.wait_for(lock, timeout_, [this] { return have_pending_ || error_.has_value() || stop_; })) {
    if (!inner_.hanging()) return unexpected(CameraErrc::kTimeout);
  }
  if (stop_ && !have_pending_ && !error_.has_value()) return unexpected(CameraErrc::kTimeout);
  if (!have_pending_) return unexpected(*error_);
  std::swap(out, pending_);
  joints_ = pending_joints_;
  have_pending_ = false;
  lock.unlock();
  cv_.notify_all();
  return {};
}

}  // namespace safetyd::drivers
