#include "daemon/incident_writer.hpp"
#include "daemon/realtime.hpp"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <limits>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "safety/diagnostics.hpp"

namespace safetyd::daemon {

namespace {

const char* kind_name(safety::EventKind k) {
  switch (k) {
    case safety::EventKind::kTransition: return "transition";
    case safety::EventKind::kFaultRaised: return "fault raised";
    case safety::EventKind::kFaultCleared: return "fault cleared";
    case safety::EventKind::kResetAccepted: return "reset accepted";
    case safety::EventKind::kResetRefused: return "reset refused";
    case safety::EventKind::kFieldSetSwitch: return "field set switch";
    case safety::EventKind::kSecondChannel: return "second channel";
  }
  return "event";
}

std::string distance_text(std::int32_t mm) {
  if (mm == std::numeric_limits<std::int32_t>::max()) return "nobody seen";
  char b[32];
  std::snprintf(b, sizeof b, "%.3f m", mm * 1e-3);
  return b;
}

void draw_pair(const safety::RecorderSlot& s, MonoTime trigger_at, const IncidentConfig& cfg, cv::Mat3b& canvas) {
  const int w = s.image[0].cols, h = s.image[0].rows;
  canvas.create(h + 40, 2 * w);
  canvas.setTo(cv::Scalar(30, 30, 30));
  for (int c = 0; c < 2; ++c) {
    cv::Mat3b view = canvas(cv::Rect(c * w, 0, w, h));
    s.image[static_cast<std::size_t>(c)].copyTo(view);
    if (!cfg.zones.empty()) {
      const std::size_t set = std::min<std::size_t>(s.meta.field_set, cfg.zones.size() - 1);
      draw_zones(view, cfg.rig.cameras[static_cast<std::size_t>(c)], cfg.base, cfg.zones[set]);
    }
    for (const auto& t : s.meta.tracks) {
      if ((t.cameras & (1U << c)) == 0) continue;
      const cv::Rect& box = t.box[static_cast<std::size_t>(c)];
      const bool located = t.distance_lo_m >= 0.F;
      const cv::Scalar col = located ? cv::Scalar(255, 255, 0) : cv::Scalar(150, 150, 150);
      cv::rectangle(view, box, col, located ? 2 : 1);
      char label[48];
      if (located)
        std::snprintf(label, sizeof label, "#%d %.2fm", t.track_id, static_cast<double>(t.distance_lo_m));
      else
        std::snprintf(label, sizeof label, "#%d", t.track_id);
      cv::putText(view, label, box.tl() + cv::Point(0, -3), cv::FONT_HERSHEY_SIMPLEX, 0.4, col, 1, cv::LINE_AA);
    }
  }
  const double dt = static_cast<double>((s.meta.captured_at - trigger_at).count()) * 1e-9;
  char line[200];
  std::snprintf(line, sizeof line, "t%+.2fs  %s (%s)  min %s  set %u  seq %llu/%llu", dt,
                safety::to_string(s.meta.state), safety::cause_message(s.meta.cause),
                distance_text(s.meta.min_distance_mm).c_str(), static_cast<unsigned>(s.meta.field_set),
                static_cast<unsigned long long>(s.meta.sequence[0]),
                static_cast<unsigned long long>(s.meta.sequence[1]));
  cv::rectangle(canvas, cv::Rect(0, h, 2 * w, 40), state_colour(s.meta.state), cv::FILLED);
  cv::putText(canvas, line, cv::Point(8, h + 26), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(255, 255, 255), 1,
              cv::LINE_AA);
}

}  // namespace

bool starts_incident(const safety::Event& e) noexcept {
  if (e.kind == safety::EventKind::kFaultRaised || e.kind == safety::EventKind::kSecondChannel) return true;
  if (e.kind != safety::EventKind::kTransition) return false;
  return !safety::more_severe(safety::SafetyState::kStop, e.to) && safety::more_severe(e.to, e.from);
}

Expected<std::unique_ptr<IncidentWriter>, std::string> IncidentWriter::open(const IncidentConfig& cfg) {
  std::error_code ec;
  std::filesystem::create_directories(cfg.folder, ec);
  if (ec) return unexpected("recorder folder " + cfg.folder + ": " + ec.message());
  // Probe now: an unwritable folder must show at start, not at the first incident.
  const std::string probe = cfg.folder + "/.safetyd-write-probe";
  {
    std::ofstream f(probe);
    if (!f) return unexpected("recorder folder " + cfg.folder + ": not writable");
  }
  std::filesystem::remove(probe, ec);

  safety::RecorderConfig rc;
  rc.history_pairs = safety::pairs_for(cfg.history_s, cfg.fps);
  rc.post_trigger_pairs = safety::pairs_for(cfg.post_s, cfg.fps);
  // The writer's time budget: it must finish a clip before the frame path wraps into it (else pairs are dropped).
  rc.spare_pairs = std::max<std::size_t>(rc.post_trigger_pairs, 1);
  rc.size = cfg.size;
  rc.type = CV_8UC3;
  auto rec = safety::FrameRecorder::create(rc);
  if (!rec) return unexpected(std::string("recorder: ") + safety::to_string(rec.error()));
  std::unique_ptr<IncidentWriter> w(new IncidentWriter());
  w->cfg_ = cfg;
  w->rec_ = std::move(*rec);
  IncidentWriter* self = w.get();
  w->writer_ = std::thread([self] { self->run(); });
  set_thread_name(w->writer_, "sd-incident");
  return w;
}

IncidentWriter::~IncidentWriter() {
  stop_.store(true, std::memory_order_release);
  cv_.notify_all();
  if (writer_.joinable()) writer_.join();
}

void IncidentWriter::offer(const cv::Mat& img0, const cv::Mat& img1, const safety::PersonChain& chain,
                           const safety::Decision& decision, std::span<const safety::Event> events,
                           MonoTime captured, std::array<std::uint64_t, 2> sequence) noexcept {
  meta_.captured_at = captured;
  meta_.sequence = sequence;
  meta_.state = decision.state;
  meta_.cause = decision.cause;
  meta_.min_distance_mm = decision.min_distance_mm;
  meta_.field_set = decision.field_set;
  meta_.tracks.clear();
  // Located persons first (they drive the decision), then the other tracks (what was seen but not located).
  for (const auto& pe : chain.result().persons) {
    safety::TrackMark m;
    m.track_id = pe.track[0] >= 0 ? pe.track[0] : pe.track[1];
    m.distance_lo_m = static_cast<float>(pe.input.distance_lo_m);
    for (std::size_t c = 0; c < 2; ++c) {
      if (pe.track[c] < 0) continue;
      for (const auto& t : chain.perception(c).tracks()) {
        if (static_cast<std::int32_t>(t.id) != pe.track[c]) continue;
        m.box[c] = t.box;
        m.cameras = static_cast<std::uint8_t>(m.cameras | (1U << c));
      }
    }
    if (!meta_.tracks.push_back(m)) break;
  }
  for (std::size_t c = 0; c < 2; ++c) {
    for (const auto& t : chain.perception(c).tracks()) {
      bool located = false;
      for (const auto& pe : chain.result().persons) located = located || pe.track[c] == static_cast<std::int32_t>(t.id);
      if (located) continue;
      safety::TrackMark m;
      m.track_id = static_cast<std::int32_t>(t.id);
      m.distance_lo_m = -1.F;
      m.cameras = static_cast<std::uint8_t>(1U << c);
      m.box[c] = t.box;
      if (!meta_.tracks.push_back(m)) break;
    }
  }
  (void)rec_->push(img0, img1, meta_);  // a refused pair (wrong size, slot still being written) is counted there
  for (const auto& e : events) {
    if (starts_incident(e)) {
      (void)rec_->trigger(e);  // a trigger during the previous clip's writing is counted as missed
      break;
    }
  }
  if (!ready_.load(std::memory_order_acquire)) {
    if (auto clip = rec_->take_clip()) {
      handed_ = *clip;
      ready_.store(true, std::memory_order_release);
      cv_.notify_one();
    }
  }
}

void IncidentWriter::run() {
  std::uint64_t n = 0;
  for (;;) {
    if (!ready_.load(std::memory_order_acquire)) {
      if (stop_.load(std::memory_order_acquire)) break;
      std::unique_lock<std::mutex> lock(m_);
      // Bounded wait: the frame path notifies without the mutex (it never blocks), so a wake-up can be missed.
      cv_.wait_for(lock, std::chrono::milliseconds(50));
      continue;
    }
    const safety::Clip clip = *handed_;
    if (write_clip(clip, ++n))
      written_.fetch_add(1, std::memory_order_acq_rel);
    else
      errors_.fetch_add(1, std::memory_order_acq_rel);
    // The hand-over slot is free again before the recorder may freeze the next clip (release comes after).
    ready_.store(false, std::memory_order_release);
    rec_->release(clip);
  }
}

bool IncidentWriter::write_clip(const safety::Clip& clip, std::uint64_t n) {
  const auto wall = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&wall, &tm);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y%m%dT%H%M%SZ", &tm);
  const safety::Event& ev = clip.trigger();
  char name[96];
  std::snprintf(name, sizeof name, "/incident-%s-%03llu-%s-0x%04x", stamp, static_cast<unsigned long long>(n),
                safety::to_string(ev.to), static_cast<unsigned>(ev.cause));
  const std::string dir = cfg_.folder + name;
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return false;
  try {
    cv::Mat3b canvas;
    cv::VideoWriter video(dir + "/clip.avi", cv::CAP_FFMPEG, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), cfg_.fps,
                          cv::Size(2 * cfg_.size.width, cfg_.size.height + 40));
    if (!video.isOpened()) return false;
    bool still = false;
    for (std::size_t i = 0; i < clip.size(); ++i) {
      draw_pair(clip[i], ev.at, cfg_, canvas);
      video.write(canvas);
      if (!still && clip[i].meta.captured_at >= ev.at) {
        still = cv::imwrite(dir + "/trigger.png", canvas);
      }
    }
    video.release();
  } catch (const cv::Exception&) {
    return false;
  }
  std::ofstream f(dir + "/event.txt");
  f << "event: " << kind_name(ev.kind) << "\n"
    << "from: " << safety::to_string(ev.from) << "\n"
    << "to: " << safety::to_string(ev.to) << "\n"
    << "cause: 0x" << std::hex << static_cast<unsigned>(ev.cause) << std::dec << " " << safety::cause_message(ev.cause)
    << "\n"
    << "track: " << ev.track_id << "\n"
    << "distance: " << distance_text(ev.distance_mm) << "\n"
    << "field_set: " << static_cast<unsigned>(ev.field_set) << "\n"
    << "monotonic_ns: " << ev.at.ns << "\n"
    << "pairs: " << clip.size() << "\n";
  if (clip.size() > 0) {
    f << "first_pair_monotonic_ns: " << clip[0].meta.captured_at.ns << "\n"
      << "last_pair_monotonic_ns: " << clip[clip.size() - 1].meta.captured_at.ns << "\n";
  }
  return static_cast<bool>(f);
}

}  // namespace safetyd::daemon
