#include "drivers/camera/replay_sources.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <thread>
#include <vector>

namespace safetyd::drivers {
namespace {

// Grey files (CDnet has some) become BGR; anything else that is not 8-bit 3-channel is a bad frame.
Expected<void, CameraErrc> to_bgr(const cv::Mat& in, cv::Mat3b& out) {
  if (in.empty() || in.depth() != CV_8U) return unexpected(CameraErrc::kBadFrame);
  if (in.channels() == 3) {
    in.copyTo(out);
  } else if (in.channels() == 1) {
    cv::cvtColor(in, out, cv::COLOR_GRAY2BGR);
  } else if (in.channels() == 4) {
    cv::cvtColor(in, out, cv::COLOR_BGRA2BGR);
  } else {
    return unexpected(CameraErrc::kBadFrame);
  }
  return {};
}

// Image files the replay source decodes: PNG, JPEG, BMP and PNM (P1-P6), told by their first bytes. OpenCV
// picks its decoder from the data's signature; this list keeps it to those four, each with a signature at byte 0
// that no decoder OpenCV tries before it matches. Why: fuzz_camera_frame (session 8) found that a file with
// "DICM" at byte 128 reaches OpenCV's DICOM decoder (GDCM), whose failed assert aborts the process.
bool supported_image(const std::vector<unsigned char>& data) {
  const std::size_t n = data.size();
  const unsigned char* head = data.data();
  static constexpr unsigned char kPng[8] = {0x89, 'P', 'N', 'G', 0x0D, 0x0A, 0x1A, 0x0A};
  if (n >= 8 && std::equal(head, head + 8, kPng)) return true;
  if (n >= 3 && head[0] == 0xFF && head[1] == 0xD8 && head[2] == 0xFF) return true;  // JPEG SOI + marker
  if (n >= 2 && head[0] == 'B' && head[1] == 'M') return true;                       // BMP
  return n >= 3 && head[0] == 'P' && head[1] >= '1' && head[1] <= '6' &&
         (head[2] == ' ' || head[2] == '\n' || head[2] == '\r' || head[2] == '\t');  // PNM
}

// The whole file into `data` (its capacity is reused from frame to frame), read once: the signature is checked
// and the image decoded from the same bytes. False when it cannot be read.
bool read_file(const std::string& path, std::vector<unsigned char>& data) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return false;
  data.clear();
  unsigned char chunk[65536];
  std::size_t got = 0;
  while ((got = std::fread(chunk, 1, sizeof chunk, f)) > 0) data.insert(data.end(), chunk, chunk + got);
  const bool ok = std::ferror(f) == 0;
  std::fclose(f);
  return ok;
}

}  // namespace

MonoTime replay_time(const ReplayTiming& timing, std::uint64_t sequence) {
  const auto offset = std::chrono::nanoseconds(
      static_cast<std::int64_t>(std::llround(static_cast<double>(sequence) * 1e9 / (timing.fps * timing.time_scale))));
  const MonoTime t = timing.start + offset;
  if (timing.pace && timing.clock != nullptr) {
    const MonoTime now = timing.clock->now();
    if (t > now) std::this_thread::sleep_for(t - now);
  }
  return t;
}

ImageSequenceSource::ImageSequenceSource(std::string pattern, int first_index, ReplayTiming timing)
    : pattern_(std::move(pattern)), next_index_(first_index), timing_(timing) {}

std::string ImageSequenceSource::path_of(int index) const {
  std::string digits = std::to_string(index < 0 ? -index : index);
  if (digits.size() < static_cast<std::size_t>(pad_width_)) {
    digits.insert(0, static_cast<std::size_t>(pad_width_) - digits.size(), zero_pad_ ? '0' : ' ');
  }
  return prefix_ + (index < 0 ? "-" : "") + digits + suffix_;
}

Expected<std::unique_ptr<ImageSequenceSource>, CameraErrc> ImageSequenceSource::open(std::string pattern,
                                                                                     int first_index,
                                                                                     ReplayTiming timing) {
  if (!(timing.fps > 0.0) || (timing.pace && timing.clock == nullptr)) return unexpected(CameraErrc::kOpenFailed);
  // The pattern holds exactly one integer conversion (%d, %06d, %5i, ...); parsed here, never passed to printf.
  const auto pct = pattern.find('%');
  if (pct == std::string::npos || pattern.find('%', pct + 1) != std::string::npos) {
    return unexpected(CameraErrc::kOpenFailed);
  }
  std::size_t i = pct + 1;
  const bool zero = i < pattern.size() && pattern[i] == '0';
  int width = 0;
  while (i < pattern.size() && pattern[i] >= '0' && pattern[i] <= '9' && width < 100) {
    width = width * 10 + (pattern[i] - '0');
    ++i;
  }
  if (i >= pattern.size() || (pattern[i] != 'd' && pattern[i] != 'i' && pattern[i] != 'u') || width >= 100) {
    return unexpected(CameraErrc::kOpenFailed);
  }
  std::unique_ptr<ImageSequenceSource> src(new ImageSequenceSource(std::move(pattern), first_index, timing));
  src->prefix_ = src->pattern_.substr(0, pct);
  src->suffix_ = src->pattern_.substr(i + 1);
  src->pad_width_ = width;
  src->zero_pad_ = zero;
  if (!read_file(src->path_of(first_index), src->file_) || !supported_image(src->file_))
    return unexpected(CameraErrc::kOpenFailed);
  try {
    const cv::Mat first = cv::imdecode(src->file_, cv::IMREAD_COLOR);
    if (first.empty()) return unexpected(CameraErrc::kOpenFailed);
    src->width_ = first.cols;
    src->height_ = first.rows;
  } catch (const cv::Exception&) {
    return unexpected(CameraErrc::kOpenFailed);
  }
  return src;
}

Expected<void, CameraErrc> ImageSequenceSource::read(CameraFrame& out) {
  const std::string path = path_of(next_index_);
  std::error_code ec;
  if (path.empty() || !std::filesystem::exists(path, ec)) return unexpected(CameraErrc::kEndOfStream);
  if (!read_file(path, file_) || !supported_image(file_)) return unexpected(CameraErrc::kBadFrame);
  try {
    const cv::Mat img = cv::imdecode(file_, cv::IMREAD_UNCHANGED);
    if (auto r = to_bgr(img, out.image); !r) return r;
  } catch (const cv::Exception&) {
    return unexpected(CameraErrc::kBadFrame);
  }
  if (out.image.cols != width_ || out.image.rows != height_) return unexpected(CameraErrc::kBadFrame);
  out.sequence = sequence_;
  out.timestamp = replay_time(timing_, sequence_);
  ++sequence_;
  ++next_index_;
  return {};
}

VideoFileSource::VideoFileSource(std::unique_ptr<cv::VideoCapture> cap, ReplayTiming timing, int w, int h)
    : cap_(std::move(cap)), timing_(timing), width_(w), height_(h) {}

VideoFileSource::~VideoFileSource() = default;

Expected<std::unique_ptr<VideoFileSource>, CameraErrc> VideoFileSource::open(const std::string& path,
                                                                           ReplayTiming timing) {
  if (timing.pace && timing.clock == nullptr) return unexpected(CameraErrc::kOpenFailed);
  try {
    // A missing file is reported as such, and only FFmpeg is asked: CAP_ANY falls through to GStreamer (which
    // loads USB plugins and leaks) and to CAP_IMAGES (which guesses a pattern from the name).
    if (std::FILE* f = std::fopen(path.c_str(), "rb"); f != nullptr) {
      std::fclose(f);
    } else {
      return unexpected(CameraErrc::kOpenFailed);
    }
    auto cap = std::make_unique<cv::VideoCapture>(path, cv::CAP_FFMPEG);
    if (!cap->isOpened()) return unexpected(CameraErrc::kOpenFailed);
    const int w = static_cast<int>(cap->get(cv::CAP_PROP_FRAME_WIDTH));
    const int h = static_cast<int>(cap->get(cv::CAP_PROP_FRAME_HEIGHT));
    if (w <= 0 || h <= 0) return unexpected(CameraErrc::kOpenFailed);
    if (!(timing.fps > 0.0)) {
      timing.fps = cap->get(cv::CAP_PROP_FPS);
      if (!(timing.fps > 0.0)) return unexpected(CameraErrc::kOpenFailed);
    }
    return std::unique_ptr<VideoFileSource>(new VideoFileSource(std::move(cap), timing, w, h));
  } catch (const cv::Exception&) {
    return unexpected(CameraErrc::kOpenFailed);
  }
}

Expected<void, CameraErrc> VideoFileSource::read(CameraFrame& out) {
  try {
    if (!cap_->read(scratch_)) return unexpected(CameraErrc::kEndOfStream);
  } catch (const cv::Exception&) {
    return unexpected(CameraErrc::kBadFrame);
  }
  if (auto r = to_bgr(scratch_, out.image); !r) return r;
  if (out.image.cols != width_ || out.image.rows != height_) return unexpected(CameraErrc::kBadFrame);
  out.sequence = sequence_;
  out.timestamp = replay_time(timing_, sequence_);
  ++sequence_;
  return {};
}

}  // namespace safetyd::drivers
