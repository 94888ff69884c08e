// Commissioning reference: the empty workspace recorded once by the installer (per camera: per-pixel mean and
// sigma of N frames, and which pixels were seen, i.e. not behind the arm), so that perception classifies the very
// first frame against it: a person present (and standing still) at start-up is found, and the scene's own
// variability (blinking screens, flickering lights) recorded over the N frames is not foreground.
//
// File format (binary, host byte order little-endian; written and read only by this module):
//   magic "SAFETYDR" (8 bytes), u32 version (= kReferenceVersion), u32 width, u32 height,
//   u32 calibration checksum (the rig's, daemon/safety_wiring rig_checksum), i64 creation time (Unix seconds),
//   u32 frames averaged, then per camera (2): u32 name length (<= 64), name bytes, f32 mean[h*w*3] (BGR),
//   f32 sigma[h*w*3], u8 known[h*w] (0 or 255); then u64 FNV-1a 64 (config::fnv1a64) of every byte before it.
// The loader checks length, checksum, version, image size, calibration checksum and every value (finite, mean and
// sigma within 0..255, known 0/255) and refuses the file with a message naming the problem: the daemon then
// refuses to start (fail closed). No OpenCV FileStorage: its parsers hang or crash on some corrupt input
// (docs/reliability.md).
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include <opencv2/core.hpp>

#include "core/expected.hpp"
#include "vision/camera_rig.hpp"

namespace safetyd::config {

inline constexpr std::uint32_t kReferenceVersion = 1;

struct CameraReference {
  std::string name;
  cv::Mat mean;    // CV_32FC3, BGR grey levels
  cv::Mat sigma;   // CV_32FC3
  cv::Mat1b known; // 255 where the empty background was seen (not behind the arm) in enough frames (recorder)
};

struct CommissioningReference {
  std::uint32_t version = kReferenceVersion;
  int width = 0;
  int height = 0;
  std::uint32_t calibration_checksum = 0;
  std::int64_t created_unix_s = 0;
  std::uint32_t frames = 0;
  std::array<CameraReference, 2> cameras;
};

enum class ReferenceErrc : std::uint8_t { kIo, kCorrupt, kVersion, kSize, kCalibration, kBadContent };
[[nodiscard]] const char* to_string(ReferenceErrc e) noexcept;

// Checksum of every calibration number of both cameras (intrinsics, size, poses) in a fixed order, FNV-1a 64 folded
// to 32 bits like the CAN checksums: what the monitor compares every pair and what a reference is recorded with.
[[nodiscard]] std::uint32_t rig_checksum(const vision::StereoRig& rig) noexcept;

struct ReferenceError {
  ReferenceErrc code = ReferenceErrc::kIo;
  std::string message;
};

// What the loaded reference must match: the camera image size and the rig's calibration checksum.
struct ReferenceExpectation {
  int width = 0;
  int height = 0;
  std::uint32_t calibration_checksum = 0;
};

[[nodiscard]] Expected<void, ReferenceError> save_reference(const std::string& path, const CommissioningReference& r);
[[nodiscard]] Expected<CommissioningReference, ReferenceError> load_reference(const std::string& path,
                                                                             const ReferenceExpectation& expect);
// The same checks on bytes in memory (the loader's core; also for tests and fuzzing).
[[nodiscard]] Expected<CommissioningReference, ReferenceError> parse_reference(const std::string& bytes,
                                                                              const ReferenceExpectation& expect,
                                                                              const std::string& name);

// Accumulates N frames of the empty workspace per camera into a reference: per pixel the mean and sigma over the
// frames in which the robot mask did not cover it; known where that is at least 2 frames and a quarter of N.
// Recording tool only (allocates).
class ReferenceRecorder {
 public:
  ReferenceRecorder(int width, int height);
  // bgr: CV_8UC3 of the size; robot_mask: CV_8UC1 nonzero where the arm is (or empty). False on a wrong frame.
  [[nodiscard]] bool add(std::size_t camera, const cv::Mat& bgr, const cv::Mat1b& robot_mask);
  // Needs at least 2 frames in each camera.
  [[nodiscard]] Expected<CommissioningReference, ReferenceError> finish(std::uint32_t calibration_checksum,
                                                                       std::int64_t created_unix_s,
                                                                       const std::array<std::string, 2>& names) const;

 private:
  int w_, h_;
  std::array<cv::Mat, 2> sum_, sum2_;
  std::array<cv::Mat1i, 2> seen_;  // frames in which each pixel was outside the robot mask
  std::array<std::uint32_t, 2> n_{0, 0};
};

}  // namespace safetyd::config
