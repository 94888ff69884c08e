// The ground-truth stereo fisheye scene simulator: renders what the robot's two upward-pointing cameras see
// for any frame index of a scenario, together with the truth (where every person is, their exact minimum
// distance to the robot, which pixels are theirs).
//
// Deterministic: a frame depends only on (scenario, seed, frame index), never on call order or wall time, so
// any frame can be rendered at any time and two simulators of the same scenario agree bit for bit.
// render() does not allocate in steady state (outputs are preallocated by the caller, see allocate()).
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "core/clock.hpp"
#include "core/expected.hpp"
#include "sim/scenario.hpp"
#include "vision/camera_rig.hpp"

namespace safetyd::sim {

inline constexpr int kMaxPeople = 8;
inline constexpr int kMaxLights = 8;
inline constexpr int kMaxScreens = 8;
inline constexpr int kMaxWindows = 8;

// Values of RenderedCamera::labels.
inline constexpr std::uint8_t kLabelBackground = 0;
inline constexpr std::uint8_t kLabelPerson = 1;
inline constexpr std::uint8_t kLabelRobot = 2;  // arm links, base, the other camera's body

struct RenderedCamera {
  cv::Mat3b image;         // BGR, width x height of the rig (640 x 480 by default)
  cv::Mat1b labels;        // kLabelBackground / kLabelPerson / kLabelRobot
  cv::Mat1b person_index;  // 0: no person; k: FrameTruth::people[k - 1]
};

struct PersonTruth {
  int id = 0;                          // PersonSpec::id
  Eigen::Vector3d position_m{0, 0, 0};  // body centre on the floor, robot frame
  Eigen::Vector3d nearest_point_m{0, 0, 0};  // the point of the body nearest to the robot (base or arm)
  double min_distance_m = 0.0;  // exact distance between the body capsules and the robot's base and links
  std::array<int, 2> visible_pixels{0, 0};  // pixels of this person in each camera's image
  double speed_mps = 0.0;
};

struct FrameTruth {
  std::int64_t frame = 0;
  MonoTime timestamp;                 // frame / fps, from 0
  std::vector<PersonTruth> people;    // people present in the room in this frame (capacity reserved once)
  std::array<double, 7> joint_rad{};  // arm joint angles S1 S2 S3 E1 E2 W1 W2
  std::array<bool, 2> camera_covered{false, false};
  std::array<bool, 2> camera_frozen{false, false};
  std::array<bool, 2> camera_stopped{false, false};  // kStop or kHang: the camera delivers nothing for this frame
  std::array<bool, 2> camera_hung{false, false};     // kHang: and the read waiting for it does not time out
  // Frame whose content each camera shows: `frame` normally, the first frozen frame while frozen (a camera
  // source repeats that frame's sequence number).
  std::array<std::int64_t, 2> content_frame{0, 0};
  // True camera poses of this frame (mounting pose and shake); rig() reports them without shake.
  std::array<Eigen::Isometry3d, 2> T_robot_camera_true{Eigen::Isometry3d::Identity(),
                                                       Eigen::Isometry3d::Identity()};
  double min_distance_m = 0.0;  // minimum over people; +inf when nobody is present
  // What happened at this frame, e.g. "light 1 off", "person 1 enters", "cam 0 covered".
  std::vector<std::string> events;
};

enum class SimErrc { kBadScenario, kBadCamera, kTooManyObjects };

struct SimError {
  SimErrc code = SimErrc::kBadScenario;
  std::string message;
};

class Simulator {
 public:
  [[nodiscard]] static Expected<Simulator, SimError> create(const ScenarioSpec& spec);

  Simulator(Simulator&&) noexcept;
  Simulator& operator=(Simulator&&) noexcept;
  Simulator(const Simulator&) = delete;
  Simulator& operator=(const Simulator&) = delete;
  ~Simulator();

  // Sizes the output buffers (once, before the first render) and reserves the truth's vectors.
  void allocate(std::array<RenderedCamera, 2>& out, FrameTruth& truth) const;

  // Renders frame `frame` (>= 0) of both cameras into `out` (allocated by allocate()) and fills `truth`.
  // Frames past frame_count() continue the scenario's timeline (people who left stay away).
  // Not thread-safe (uses internal scratch buffers); one simulator per thread.
  void render(std::int64_t frame, std::array<RenderedCamera, 2>& out, FrameTruth& truth);

  // Truth only (no images): cheap, for summaries and tests. visible_pixels stay 0.
  void truth(std::int64_t frame, FrameTruth& truth) const;

  [[nodiscard]] std::int64_t frame_count() const;
  [[nodiscard]] double fps() const;
  [[nodiscard]] MonoTime timestamp(std::int64_t frame) const;
  // The true static calibration of both cameras (intrinsics, mounting pose with its mounting error): what a
  // perfect calibration would measure. Per-frame shake is not in it (see FrameTruth::T_robot_camera_true).
  [[nodiscard]] const vision::StereoRig& rig() const;
  [[nodiscard]] const ScenarioSpec& spec() const;

  struct Impl;

 private:
  explicit Simulator(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace safetyd::sim
