// Replay camera sources: numbered image files (the folders safety-sim writes, CDnet's input/in%06d.jpg) and
// video files. Timestamps follow the recording's frame rate from a given start; with pacing on, read() waits
// until that time on the real clock (real timing), otherwise it returns at once (as fast as possible, for
// evaluation on a virtual timeline).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "drivers/camera/camera_source.hpp"

namespace cv {
class VideoCapture;
}

namespace safetyd::drivers {

struct ReplayTiming {
  double fps = 30.0;
  MonoTime start{};
  bool pace = false;                        // wait for each frame's time on `clock`
  const MonotonicClock* clock = nullptr;  // required when pace is true
  // Scene seconds per wall second when paced (soaks: faster than real time, yet paced, so that no thread is
  // CPU-bound and frames are dropped as a live camera drops them when the reader falls behind). 1: real time.
  double time_scale = 1.0;
};

// Files named by a printf pattern with one integer, e.g. "run/cam0/%06d.png" or "cdnet/input/in%06d.jpg".
class ImageSequenceSource final : public CameraSource {
 public:
  // Opens the first frame to learn the size; fails when it does not exist or is not an image.
  [[nodiscard]] static Expected<std::unique_ptr<ImageSequenceSource>, CameraErrc> open(std::string pattern,
                                                                                      int first_index,
                                                                                      ReplayTiming timing);
  [[nodiscard]] Expected<void, CameraErrc> read(CameraFrame& out) override;
  [[nodiscard]] int width() const override { return width_; }
  [[nodiscard]] int height() const override { return height_; }
  [[nodiscard]] std::string path_of(int index) const;

 private:
  ImageSequenceSource(std::string pattern, int first_index, ReplayTiming timing);
  std::string pattern_;
  std::string prefix_;
  std::string suffix_;
  std::vector<unsigned char> file_;  // the current file's bytes (capacity reused)
  int pad_width_ = 0;
  bool zero_pad_ = false;
  int next_index_;
  std::uint64_t sequence_ = 0;
  ReplayTiming timing_;
  int width_ = 0;
  int height_ = 0;
};

class VideoFileSource final : public CameraSource {
 public:
  [[nodiscard]] static Expected<std::unique_ptr<VideoFileSource>, CameraErrc> open(const std::string& path,
                                                                                  ReplayTiming timing);
  ~VideoFileSource() override;
  [[nodiscard]] Expected<void, CameraErrc> read(CameraFrame& out) override;
  [[nodiscard]] int width() const override { return width_; }
  [[nodiscard]] int height() const override { return height_; }

 private:
  VideoFileSource(std::unique_ptr<cv::VideoCapture> cap, ReplayTiming timing, int w, int h);
  std::unique_ptr<cv::VideoCapture> cap_;
  ReplayTiming timing_;
  std::uint64_t sequence_ = 0;
  int width_;
  int height_;
  cv::Mat scratch_;
};

// Waits (if pacing) and returns the timestamp of frame `sequence` on the replay timeline.
[[nodiscard]] MonoTime replay_time(const ReplayTiming& timing, std::uint64_t sequence);

}  // namespace safetyd::drivers
