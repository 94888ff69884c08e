#include "daemon/demo_recorder.hpp"
#include "daemon/realtime.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace safetyd::daemon {
using demo_detail::Box;
using demo_detail::Sample;
using demo_detail::Slot;
Expected<std::unique_ptr<DemoRecorder>, std::string> DemoRecorder::open(const std::string& folder,
                                                                      const vision::StereoRig& rig, double fps,
                                                                      std::vector<DemoZones> zones,
                                                                      safety::BaseFootprint base) {
  std::unique_ptr<DemoRecorder> r(new DemoRecorder());
  std::error_code ec;
  std::filesystem::create_directories(folder, ec);
  if (ec) return unexpected("output folder " + folder + ": " + ec.message());
  r->folder_ = folder;
  r->rig_ = rig;
  r->fps_ = fps;
  r->zones_ = std::move(zones);
  r->base_ = base;
  const auto& p = rig.cameras[0].model.params();
  try {
    r->video_ = std::make_unique<cv::VideoWriter>(folder + "/cameras.avi", cv::CAP_FFMPEG,
                                                  cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), fps,
                                                  cv::Size(2 * p.width, p.height + 40));
  } catch (const cv::Exception& e) {
    return unexpected("video " + folder + "/cameras.avi: " + e.what());
  }
  if (!r->video_->isOpened()) return unexpected("video " + folder + "/cameras.avi: cannot open for writing (MJPG)");
  for (std::uint8_t i = 0; i < r->slots_.size(); ++i) (void)r->free_.try_push(i);
  r->samples_.reserve(1 << 16);
  DemoRecorder* self = r.get();
  r->writer_ = std::thread([self] { self->run(); });
  set_thread_name(r->writer_, "sd-demo-rec");
  return r;
}

DemoRecorder::~DemoRecorder() {
  stop_.store(true, std::memory_order_release);
  cv_.notify_all();
  if (writer_.joinable()) writer_.join();
}

void DemoRecorder::offer(const cv::Mat& img0, const cv::Mat& img1, const safety::PersonChain& chain,
                         const safety::Decision& decision, MonoTime t) noexcept {
  std::uint8_t i = 0;
  if (!free_.try_pop(i)) {
    skipped_.fetch_add(1, std::memory_order_relaxed);
    return;
  }
  Slot& s = slots_[i];
  s.t = t;
  s.decision = decision;
  img0.copyTo(s.images[0]);  // allocates on the first use of the slot only
  img1.copyTo(s.images[1]);
  const auto& persons = chain.result().persons;
  for (std::size_t c = 0; c < 2; ++c) {
    s.boxes[c].clear();
    for (const auto& tr : chain.perception(c).tracks()) {
      Box b;
      b.box = tr.box;
      b.id = static_cast<std::int32_t>(tr.id);
      b.confirmed = tr.confirmed && !tr.artefact;
      for (const auto& pe : persons) {
        if (pe.track[c] == b.id) b.distance_m = static_cast<float>(pe.input.distance_lo_m);
      }
      if (!s.boxes[c].push_back(b)) break;
    }
  }
  (void)full_.try_push(i);  // cannot fail: at most slots_.size() indices exist
  cv_.notify_one();
}

void DemoRecorder::draw(Slot& s, cv::Mat3b& canvas) {
  const int w = s.images[0].cols, h = s.images[0].rows;
  canvas.create(h + 40, 2 * w);
  canvas.setTo(cv::Scalar(30, 30, 30));
  const std::size_t set = std::min<std::size_t>(s.decision.field_set, zones_.empty() ? 0 : zones_.size() - 1);
  for (std::size_t c = 0; c < 2; ++c) {
    cv::Mat3b view = canvas(cv::Rect(static_cast<int>(c) * w, 0, w, h));
    s.images[c].copyTo(view);
    if (!zones_.empty()) {
      draw_zones(view, rig_.cameras[c], base_, zones_[set]);
    }
    for (const Box& b : s.boxes[c]) {
      const cv::Scalar col = b.distance_m >= 0 ? cv::Scalar(255, 255, 0) : cv::Scalar(150, 150, 150);
      cv::rectangle(view, b.box, col, b.confirmed ? 2 : 1);
      char label[48];
      if (b.distance_m >= 0)
        std::snprintf(label, sizeof label, "#%d %.2fm", b.id, static_cast<double>(b.distance_m));
      else
        std::snprintf(label, sizeof label, "#%d", b.id);
      cv::putText(view, label, b.box.tl() + cv::Point(0, -3), cv::FONT_HERSHEY_SIMPLEX, 0.4, col, 1, cv::LINE_AA);
    }
  }
  const double t_s = have_t0_ ? static_cast<double>((s.t - t0_).count()) * 1e-9 : 0.0;
  char line[160];
  if (s.decision.min_distance_mm == std::numeric_limits<std::int32_t>::max())
    std::snprintf(line, sizeof line, "t=%.2fs  %s  nobody seen  field set %u", t_s, safety::to_string(s.decision.state),
                  static_cast<unsigned>(s.decision.field_set));
  else
    std::snprintf(line, sizeof line, "t=%.2fs  %s  min distance %.2f m  field set %u", t_s,
                  safety::to_string(s.decision.state), s.decision.min_distance_mm * 1e-3,
                  static_cast<unsigned>(s.decision.field_set));
  cv::rectangle(canvas, cv::Rect(0, h, 2 * w, 40), state_colour(s.decision.state), cv::FILLED);
  cv::putText(canvas, line, cv::Point(10, h + 27), cv::FONT_HERSHEY_SIMPLEX, 0.7, cv::Scalar(255, 255, 255), 2,
              cv::LINE_AA);
}

void DemoRecorder::run() {
  cv::Mat3b canvas;
  for (;;) {
    std::uint8_t i = 0;
    if (!full_.try_pop(i)) {
      if (stop_.load(std::memory_order_acquire)) break;
      std::unique_lock<std::mutex> lock(m_);
      cv_.wait_for(lock, std::chrono::milliseconds(50));
      continue;
    }
    Slot& s = slots_[i];
    if (!have_t0_) {
      t0_ = s.t;
      have_t0_ = true;
    }
    try {
      draw(s, canvas);
      video_->write(canvas);
      // A still every 10 s, for documents and for viewers without a video player.
      const double t_s = static_cast<double>((s.t - t0_).count()) * 1e-9;
      if (t_s >= next_still_s_) {
        char name[64];
        std::snprintf(name, sizeof name, "/still_%03.0fs.png", next_still_s_);
        (void)cv::imwrite(folder_ + name, canvas);
        next_still_s_ += 10.0;
      }
    } catch (const cv::Exception&) {
      // A failed frame leaves a gap in the video; the decision path is not affected.
    }
    const bool nobody = s.decision.min_distance_mm == std::numeric_limits<std::int32_t>::max();
    samples_.push_back(Sample{static_cast<double>((s.t - t0_).count()) * 1e-9,
                              nobody ? -1.0 : s.decision.min_distance_mm * 1e-3, s.decision.state});
    (void)free_.try_push(i);
  }
  video_->release();

  // distance.csv and distance.png: the commanded state as bands, the conservative minimum distance as a line.
  if (std::FILE* f = std::fopen((folder_ + "/distance.csv").c_str(), "w")) {
    std::fprintf(f, "t_s,min_distance_m,state\n");
    for (const auto& x : samples_) std::fprintf(f, "%.3f,%.3f,%s\n", x.t_s, x.distance_m, safety::to_string(x.state));
    std::fclose(f);
  }
  if (samples_.empty()) return;
  const int W = 1200, H = 440, L = 60, R = 20, T = 20, B = 70;
  cv::Mat3b plot(H, W, cv::Vec3b(255, 255, 255));
  const double t_max = std::max(1.0, samples_.back().t_s);
  double d_max = 1.0;
  for (const auto& z : zones_) d_max = std::max(d_max, z.warning_m * 1.5);
  for (const auto& x : samples_) d_max = std::max(d_max, std::min(x.distance_m, 10.0));
  auto X = [&](double t) { return L + static_cast<int>((W - L - R) * t / t_max); };
  auto Y = [&](double d) { return H - B - static_cast<int>((H - T - B) * std::clamp(d, 0.0, d_max) / d_max); };
  for (std::size_t k = 0; k + 1 < samples_.size(); ++k) {
    const cv::Scalar c = state_colour(samples_[k].state);
    cv::rectangle(plot, cv::Point(X(samples_[k].t_s), T), cv::Point(X(samples_[k + 1].t_s), H - B),
                  cv::Scalar(c[0] * 0.35 + 165, c[1] * 0.35 + 165, c[2] * 0.35 + 165), cv::FILLED);
  }
  for (const auto& z : zones_) {
    cv::line(plot, {L, Y(z.protective_m)}, {W - R, Y(z.protective_m)}, {40, 40, 220}, 1);
    cv::line(plot, {L, Y(z.warning_m)}, {W - R, Y(z.warning_m)}, {0, 160, 200}, 1);
  }
  for (std::size_t k = 0; k + 1 < samples_.size(); ++k) {
    if (samples_[k].distance_m < 0 || samples_[k + 1].distance_m < 0) continue;
    cv::line(plot, {X(samples_[k].t_s), Y(samples_[k].distance_m)}, {X(samples_[k + 1].t_s), Y(samples_[k + 1].distance_m)},
             {0, 0, 0}, 2, cv::LINE_AA);
  }
  cv::rectangle(plot, cv::Point(L, T), cv::Point(W - R, H - B), {0, 0, 0}, 1);
  for (int s = 0; s <= static_cast<int>(t_max); s += std::max(1, static_cast<int>(t_max / 10))) {
    cv::putText(plot, std::to_string(s) + "s", {X(s) - 8, H - B + 18}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {0, 0, 0}, 1);
  }
  for (double d = 0; d <= d_max + 1e-9; d += 1.0) {
    char lab[16];
    std::snprintf(lab, sizeof lab, "%.0f m", d);
    cv::putText(plot, lab, {8, Y(d) + 4}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {0, 0, 0}, 1);
  }
  cv::putText(plot, "conservative minimum distance (black); protective (red) and warning (amber) field sizes;",
              {L, H - 30}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {0, 0, 0}, 1);
  cv::putText(plot, "bands: commanded state (green RUN, yellow SLOW, red STOP, purple FAULT)", {L, H - 10},
              cv::FONT_HERSHEY_SIMPLEX, 0.45, {0, 0, 0}, 1);
  try {
    (void)cv::imwrite(folder_ + "/distance.png", plot);
  } catch (const cv::Exception&) {
  }
}

}  // namespace safetyd::daemon
