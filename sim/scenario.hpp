// A scenario for the scene simulator: everything that decides what the two cameras see, as plain values.
// config/scenario_loader parses TOML into this struct (docs/scenarios.md lists every key); the simulator only
// reads it. Frames: robot base frame (x forward, y left, z up, origin on the floor under the base centre);
// the room is fixed in that frame (the base does not drive in a scenario).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace safetyd::sim {

// Colour as 8-bit B, G, R reflectance / emission (OpenCV order, because the images are BGR).
struct Bgr {
  double b = 128, g = 128, r = 128;
};

// Intrinsics of both cameras (they are the same lens type; per-camera focal spread is not modelled).
struct IntrinsicsSpec {
  double fx = 160.0, fy = 160.0, cx = 319.5, cy = 239.5;  // pixels
  std::array<double, 4> k{0.03, -0.006, 0.0008, -0.00005};  // KB4 k1..k4, d(theta) strictly increasing
  double max_incidence_deg = 92.5;                          // half of the 185 degree field of view
  int width = 640, height = 480;
};

// The two cameras sit on the base, on either side of `centre_m`, along the direction `yaw_deg` (from +x):
// camera 0 at centre + b/2 (cos yaw, sin yaw), camera 1 at centre - b/2 (cos yaw, sin yaw), both at height_m.
// Each camera's x axis points along the baseline (from camera 1 to camera 0), z up, so each sees the other
// at the left/right edge of its image. The default keeps the line between them clear of the arm's column.
struct RigSpec {
  double baseline_m = 0.40;
  double height_m = 0.50;  // optical centres above the floor
  double yaw_deg = 90.0;
  Eigen::Vector2d centre_m{0.25, 0.0};
  IntrinsicsSpec intrinsics;
  // Per-camera mounting error (roll, pitch, yaw in degrees) of the TRUE pose; cameras point up (z up).
  std::array<std::array<double, 3>, 2> mount_rpy_deg{};
};

enum class BaseShape { kBox, kCylinder };

// The mobile base below the arm: an axis-aligned box (length along x, width along y) or a vertical cylinder,
// standing on the floor, centred on the origin.
struct BaseSpec {
  BaseShape shape = BaseShape::kBox;
  double length_m = 0.70;
  double width_m = 0.60;
  double radius_m = 0.35;
  double height_m = 0.45;
  Bgr colour{70, 70, 75};
};

struct JointWaypoint {
  double t_s = 0.0;
  std::array<double, 7> q_rad{};
};

// PA10-7C-like arm: modified DH of /work/shared/robot/pa10-7c.md, mounted at mount_m (robot frame, z up).
struct ArmSpec {
  Eigen::Vector3d mount_m{0.0, 0.0, 0.45};
  // Capsule radii: base column (S1), upper arm (S2-S3-E1), forearm (E2), wrist (W1-W2), tool.
  std::array<double, 5> radius_m{0.10, 0.09, 0.08, 0.065, 0.05};
  double tool_length_m = 0.12;
  // Joint trajectory: smooth (C1, cosine-blended) interpolation between waypoints; loops when loop = true.
  std::vector<JointWaypoint> trajectory;
  bool loop = true;
  Bgr colour{225, 225, 220};
};

struct LightSpec {
  Eigen::Vector2d xy_m{0.0, 0.0};  // on the ceiling
  double size_m = 0.60;            // square panel
  double intensity = 1.0;          // relative
  double flicker_depth = 0.0;      // 0..1, fraction of the intensity that flickers
  double flicker_hz = 0.0;         // apparent flicker frequency (after aliasing at the frame rate)
  // Intervals [off_s, on_s) during which the light is switched off.
  std::vector<std::array<double, 2>> off_intervals_s;
};

enum class Wall { kNorth, kSouth, kEast, kWest };  // +y, -y, +x, -x

// A rectangle on a wall: `along_m` is the centre coordinate along the wall (x for north/south, y for east/west).
struct WallRect {
  Wall wall = Wall::kEast;
  double along_m = 0.0;
  double width_m = 1.0;
  double bottom_m = 0.9;
  double top_m = 2.1;
};

struct ScreenSpec {
  WallRect rect{Wall::kWest, 0.0, 0.5, 1.1, 1.4};
  Bgr colour{230, 200, 160};
  double blink_period_s = 2.0;  // content toggles bright/dark once per half period
  double duty = 0.5;            // fraction of the period the screen is bright
  double phase_s = 0.0;
};

struct RoomSpec {
  double x_min_m = -4.0, x_max_m = 5.0, y_min_m = -4.0, y_max_m = 4.0;
  double height_m = 2.8;
  Bgr wall_colour{170, 180, 185};
  Bgr ceiling_colour{200, 200, 200};
  Bgr floor_colour{90, 100, 110};
  std::vector<WallRect> windows;
  std::vector<LightSpec> lights;
  std::vector<ScreenSpec> screens;
  double ambient = 0.08;  // light level that remains with every light off and no daylight
};

struct DaylightSpec {
  double level = 0.35;        // relative to one ceiling light
  double variation = 0.15;    // relative amplitude of the slow change
  double period_s = 300.0;    // period of the slow change
};

struct PersonWaypoint {
  Eigen::Vector2d xy_m{0.0, 0.0};
  double speed_mps = 1.2;  // walking speed on the way to this waypoint (ignored for the first one)
  double wait_s = 0.0;     // stands still here this long after arriving
};

enum class ClothingPattern { kPlain, kStripes, kChecks };

struct PersonSpec {
  int id = 1;
  double height_m = 1.75;
  double start_s = 0.0;        // appears at the first waypoint at this time
  bool leave_at_end = true;    // disappears after the last waypoint's wait; otherwise stays standing there
  std::vector<PersonWaypoint> path;
  Bgr shirt{60, 60, 160};
  Bgr trousers{90, 60, 40};
  Bgr skin{120, 150, 200};
  Bgr hair{30, 35, 40};
  ClothingPattern pattern = ClothingPattern::kPlain;
};

// kStop: the camera delivers no frames at all during the window (a dead driver or cable); a stereo source then
// delivers no pairs. kHang: as kStop, and the driver call that waits for the next frame does not return at its
// timeout either (a driver stuck in the kernel): the capture stage of the pipeline stalls for the window. Only the
// simulated source acts on them: they are scenario keys, no daemon setting reaches them.
enum class CameraFault { kCover, kFreeze, kStop, kHang };

struct CameraFaultSpec {
  int camera = 0;
  CameraFault kind = CameraFault::kCover;
  double start_s = 0.0;
  double end_s = 0.0;
};

struct NoiseSpec {
  double sigma_dn = 2.0;  // additive Gaussian sensor noise, digital numbers
};

struct ShakeSpec {
  double amplitude_deg = 0.15;  // camera rotation jitter (about 0.4 px at the default focal length)
  int poses = 4;                // discrete jitter poses besides the nominal one (0: no shake)
  double hold_s = 0.1;          // a jitter pose lasts this long
};

struct ScenarioSpec {
  std::string name;
  std::string description;
  std::uint64_t seed = 1;
  double duration_s = 30.0;
  double fps = 30.0;
  RigSpec rig;
  BaseSpec base;
  ArmSpec arm;
  RoomSpec room;
  DaylightSpec daylight;
  std::vector<PersonSpec> people;
  std::vector<CameraFaultSpec> camera_faults;
  NoiseSpec noise;
  ShakeSpec shake;
};

// The scene every scenario starts from (room, lights, windows, screens, arm trajectory); the loader overlays
// the file's keys on it. Not a scenario by itself: it has no people.
[[nodiscard]] ScenarioSpec default_scenario();

}  // namespace safetyd::sim
