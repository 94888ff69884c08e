#include "sim/simulator.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>

#include "sim/geometry.hpp"
#include "sim/pa10_kinematics.hpp"
#include "sim/person_model.hpp"

namespace safetyd::sim {

namespace {

constexpr double kDeg = M_PI / 180.0;
constexpr float kLayerScale = 50.0f;  // a layer byte of 50 is the irradiance that shows a surface at its albedo
constexpr int kBlackLevel = 3;        // sensor black level (DN)
constexpr int kCoveredLevel = 7;      // a lens cap still leaks a little light
constexpr std::size_t kNoiseSlack = 65536;
constexpr int kMaxPrims = kArmCapsules + kMaxPeople * kPersonParts;

// Layers of the cached static shading: constant emission (the LEDs), daylight, then one per ceiling light.
constexpr int kLayerConst = 0;
constexpr int kLayerDay = 1;
constexpr int kLayerLight0 = 2;
constexpr int kStaticLayers = kLayerLight0 + kMaxLights;

// splitmix64 finaliser: the one source of pseudo-randomness, so every value is a pure function of its inputs.
std::uint64_t mix(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}
std::uint64_t hash3(std::uint64_t a, std::uint64_t b, std::uint64_t c) { return mix(a ^ mix(b ^ mix(c))); }
double unit(std::uint64_t h) { return static_cast<double>(h >> 11) * 0x1p-53; }
std::uint64_t cell(double v) { return static_cast<std::uint64_t>(static_cast<std::int64_t>(std::floor(v))); }
double hash01(std::uint64_t salt, double x, double y) { return unit(hash3(salt, cell(x), cell(y))); }

std::uint8_t sat_u8(float v) {
  return static_cast<std::uint8_t>(std::clamp(v + 0.5f, 0.0f, 255.0f));
}

enum class Surf : std::uint8_t { kNone, kFloor, kCeiling, kWallN, kWallS, kWallE, kWallW, kBase, kCamBody, kCamLens, kLed };

struct Hit {
  double t = std::numeric_limits<double>::infinity();
  Surf surf = Surf::kNone;
  Eigen::Vector3d n{0, 0, 1};
};

struct Rect {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // [x0, x1) x [y0, y1)
  [[nodiscard]] bool empty() const { return x1 <= x0 || y1 <= y0; }
};

// Cached static view of one camera in one shake pose.
struct PoseCache {
  Eigen::Isometry3d T_robot_camera = Eigen::Isometry3d::Identity();
  cv::Mat3b albedo;                           // 0 outside the image circle
  std::array<cv::Mat1b, kStaticLayers> layer;  // empty Mat: unused layer
  std::array<cv::Mat1b, kMaxScreens> screen;
  std::array<Rect, kMaxScreens> screen_rect;
  cv::Mat1b labels;
};

struct CameraCache {
  vision::CameraCalibration calib;
  std::vector<float> ray;  // unit ray per pixel (camera frame), zero outside the image circle
  std::vector<std::array<int, 2>> span;  // per row: [first, last + 1) of valid pixels
  std::vector<PoseCache> poses;
};

struct Lighting {
  std::array<std::array<float, 3>, kStaticLayers> w{};
  std::array<std::array<float, 3>, kMaxScreens> screen_w{};
  std::array<float, 3> ambient{};
  std::array<float, 3> dynamic{};  // light level on moving bodies (people, arm)
};

struct Prim {
  // Camera-frame capsule in float (per-pixel math), with the terms that do not depend on the ray.
  float ax, ay, az, bax, bay, baz;
  float baba, baoa, c_cyl, r2, aa_r2, bb_r2, inv_r, len;
  float ux, uy, uz, vx, vy, vz;  // basis around the axis (texture angle)
  std::array<float, 3> colour;
  std::uint8_t label, owner;  // owner: 0 robot, k person slot k (1-based)
  Material material;
  ClothingPattern pattern;
  std::uint32_t salt;
  Rect rect;
};

struct SceneState {
  double t = 0;
  std::array<double, 7> q{};
  std::array<Capsule, kArmCapsules> arm{};
  int n_people = 0;
  std::array<PersonPose, kMaxPeople> people{};
  std::array<int, kMaxPeople> spec_index{};
};

// cv::Mat::setTo allocates a scratch buffer on every call; the per-frame path clears with memset instead.
void zero(cv::Mat& m) {
  for (int y = 0; y < m.rows; ++y) std::memset(m.ptr(y), 0, m.elemSize() * static_cast<std::size_t>(m.cols));
}

double smooth_blend(double u) { return 0.5 - 0.5 * std::cos(M_PI * std::clamp(u, 0.0, 1.0)); }

Eigen::Matrix3d rpy(double roll, double pitch, double yaw) {
  return (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

}  // namespace

struct Simulator::Impl {
  ScenarioSpec spec;
  vision::StereoRig rig;
  int width = 0, height = 0;
  std::int64_t frames = 0;
  std::array<CameraCache, 2> cams;
  std::vector<PersonTimeline> people;
  std::vector<std::pair<std::int64_t, std::string>> events;  // sorted by frame
  std::vector<std::int8_t> noise;
  std::vector<Capsule> camera_capsules;  // both camera bodies (robot parts for distances)
  std::array<Eigen::Matrix3d, 8> shake_rot{};
  // Scratch (render is not const because of these).
  std::vector<float> depth;
  std::vector<float> erow;
  std::array<Prim, kMaxPrims> prims{};
  SceneState state_now, state_old;

  // ---------------------------------------------------------------- timeline
  [[nodiscard]] double time_of(std::int64_t f) const { return static_cast<double>(f) / spec.fps; }
  [[nodiscard]] std::int64_t frame_at(double t) const {
    return static_cast<std::int64_t>(std::ceil(t * spec.fps - 1e-6));
  }

  [[nodiscard]] std::array<double, 7> joints_at(double t) const {
    const auto& tr = spec.arm.trajectory;
    std::array<double, 7> q{};
    if (tr.empty()) return q;
    if (tr.size() == 1) return tr.front().q_rad;
    const double t0 = tr.front().t_s, t1 = tr.back().t_s;
    double tt = t;
    if (spec.arm.loop && t1 > t0) tt = t0 + std::fmod(std::max(0.0, t - t0), t1 - t0);
    if (tt <= t0) return tr.front().q_rad;
    if (tt >= t1) return tr.back().q_rad;
    std::size_t i = 1;
    while (i + 1 < tr.size() && tr[i].t_s < tt) ++i;
    const auto& a = tr[i - 1];
    const auto& b = tr[i];
    const double u = smooth_blend((tt - a.t_s) / (b.t_s - a.t_s));
    for (std::size_t j = 0; j < 7; ++j) q[j] = a.q_rad[j] + u * (b.q_rad[j] - a.q_rad[j]);
    return q;
  }

  void scene_at(std::int64_t f, SceneState& st) const {
    st.t = time_of(f);
    st.q = joints_at(st.t);
    Eigen::Isometry3d mount = Eigen::Isometry3d::Identity();
    mount.translation() = spec.arm.mount_m;
    st.arm = pa10_capsules(pa10_frames(mount, st.q), spec.arm.radius_m, spec.arm.tool_length_m);
    st.n_people = 0;
    for (std::size_t i = 0; i < people.size(); ++i) {
      PersonPose p = people[i].pose_at(st.t);
      if (!p.present) continue;
      st.people[static_cast<std::size_t>(st.n_people)] = p;
      st.spec_index[static_cast<std::size_t>(st.n_people)] = static_cast<int>(i);
      ++st.n_people;
    }
  }

  [[nodiscard]] bool fault_active(int cam, CameraFault kind, double t, double* start) const {
    for (const auto& f : spec.camera_faults) {
      if (f.camera == cam && f.kind == kind && t >= f.start_s && t < f.end_s) {
        if (start) *start = f.start_s;
        return true;
      }
    }
    return false;
  }

  [[nodiscard]] int shake_pose(int cam, std::int64_t f) const {
    if (spec.shake.poses <= 0 || spec.shake.amplitude_deg <= 0.0) return 0;
    const auto block = static_cast<std::uint64_t>(std::floor(time_of(f) / spec.shake.hold_s));
    return static_cast<int>(hash3(spec.seed, 100 + static_cast<std::uint64_t>(cam), block) %
                            static_cast<std::uint64_t>(spec.shake.poses + 1));
  }

  [[nodiscard]] bool light_on(const LightSpec& l, double t) const {
    for (const auto& iv : l.off_intervals_s)
      if (t >= iv[0] && t < iv[1]) return false;
    return true;
  }

  [[nodiscard]] Lighting lighting_at(double t) const {
    Lighting L;
    const std::array<float, 3> warm{0.95f, 1.0f, 1.04f}, cool{1.08f, 1.0f, 0.90f};
    const double day = spec.daylight.level * (1.0 + spec.daylight.variation * std::sin(2 * M_PI * t / spec.daylight.period_s));
    double dyn = spec.room.ambient + 0.35 * day;
    for (int c = 0; c < 3; ++c) {
      L.w[kLayerConst][static_cast<std::size_t>(c)] = 1.0f;
      L.w[kLayerDay][static_cast<std::size_t>(c)] = static_cast<float>(day) * cool[static_cast<std::size_t>(c)];
      L.ambient[static_cast<std::size_t>(c)] = static_cast<float>(spec.room.ambient);
    }
    std::array<double, 3> dyn_rgb{0, 0, 0};
    for (std::size_t i = 0; i < spec.room.lights.size(); ++i) {
      const LightSpec& l = spec.room.lights[i];
      double w = 0.0;
      if (light_on(l, t)) {
        // Aliased mains flicker plus a little irregularity, as failing tubes and PWM drivers show at 30 fps.
        const double wave = 0.5 + 0.5 * std::sin(2 * M_PI * l.flicker_hz * t + 1.3 * static_cast<double>(i));
        const double jitter = unit(hash3(spec.seed, 200 + i, static_cast<std::uint64_t>(std::floor(t * spec.fps))));
        w = l.intensity * (1.0 - l.flicker_depth * (0.8 * wave + 0.2 * jitter));
      }
      for (std::size_t c = 0; c < 3; ++c) {
        L.w[static_cast<std::size_t>(kLayerLight0) + i][c] = static_cast<float>(w) * warm[c];
        dyn_rgb[c] += 0.62 * w / static_cast<double>(std::max<std::size_t>(1, spec.room.lights.size())) * static_cast<double>(warm[c]);
      }
    }
    for (std::size_t c = 0; c < 3; ++c)
      L.dynamic[c] = static_cast<float>(dyn * static_cast<double>(cool[c]) + dyn_rgb[c]);
    for (std::size_t i = 0; i < spec.room.screens.size(); ++i) {
      const ScreenSpec& s = spec.room.screens[i];
      const double ph = std::fmod(t + s.phase_s, s.blink_period_s);
      const float w = ph < s.duty * s.blink_period_s ? 1.0f : 0.04f;
      L.screen_w[i] = {w, w, w};
    }
    return L;
  }

  // ---------------------------------------------------------------- static scene
  [[nodiscard]] Hit intersect_static(const Eigen::Vector3d& o, const Eigen::Vector3d& d, int own_cam) const {
    Hit h;
    const RoomSpec& r = spec.room;
    // Room: the ray starts inside the box and leaves through exactly one face.
    auto face = [&](double dcomp, double ocomp, double lo, double hi, Surf slo, Surf shi, const Eigen::Vector3d& nlo) {
      if (dcomp > 1e-12) {
        const double t = (hi - ocomp) / dcomp;
        if (t < h.t) h = {t, shi, -nlo};
      } else if (dcomp < -1e-12) {
        const double t = (lo - ocomp) / dcomp;
        if (t < h.t) h = {t, slo, nlo};
      }
    };
    face(d.x(), o.x(), r.x_min_m, r.x_max_m, Surf::kWallW, Surf::kWallE, Eigen::Vector3d::UnitX());
    face(d.y(), o.y(), r.y_min_m, r.y_max_m, Surf::kWallS, Surf::kWallN, Eigen::Vector3d::UnitY());
    face(d.z(), o.z(), 0.0, r.height_m, Surf::kFloor, Surf::kCeiling, Eigen::Vector3d::UnitZ());
    // Base.
    const BaseSpec& b = spec.base;
    if (b.shape == BaseShape::kBox) {
      const Eigen::Vector3d lo(-b.length_m / 2, -b.width_m / 2, 0), hi(b.length_m / 2, b.width_m / 2, b.height_m);
      double tmin = 0, tmax = std::numeric_limits<double>::infinity();
      int axis = -1;
      bool hit = true;
      for (int k = 0; k < 3 && hit; ++k) {
        if (std::abs(d[k]) < 1e-12) {
          if (o[k] < lo[k] || o[k] > hi[k]) hit = false;
          continue;
        }
        double t1 = (lo[k] - o[k]) / d[k], t2 = (hi[k] - o[k]) / d[k];
        if (t1 > t2) std::swap(t1, t2);
        if (t1 > tmin) {
          tmin = t1;
          axis = k;
        }
        tmax = std::min(tmax, t2);
        if (tmin > tmax) hit = false;
      }
      if (hit && axis >= 0 && tmin > 0 && tmin < h.t) {
        Eigen::Vector3d n = Eigen::Vector3d::Zero();
        n[axis] = d[axis] > 0 ? -1 : 1;
        h = {tmin, Surf::kBase, n};
      }
    } else {
      // Side of the vertical cylinder, then its top.
      const double a = d.x() * d.x() + d.y() * d.y();
      const double bb = o.x() * d.x() + o.y() * d.y();
      const double c = o.x() * o.x() + o.y() * o.y() - b.radius_m * b.radius_m;
      const double disc = bb * bb - a * c;
      if (a > 1e-12 && disc >= 0) {
        const double t = (-bb - std::sqrt(disc)) / a;
        const Eigen::Vector3d p = o + t * d;
        if (t > 0 && p.z() >= 0 && p.z() <= b.height_m && t < h.t) h = {t, Surf::kBase, Eigen::Vector3d(p.x(), p.y(), 0).normalized()};
      }
      if (d.z() < -1e-12 && o.z() > b.height_m) {
        const double t = (b.height_m - o.z()) / d.z();
        const Eigen::Vector3d p = o + t * d;
        if (p.x() * p.x() + p.y() * p.y() <= b.radius_m * b.radius_m && t < h.t) h = {t, Surf::kBase, Eigen::Vector3d::UnitZ()};
      }
    }
    // The other camera's body, lens and LED (the own camera never sees itself).
    for (int cam = 0; cam < 2; ++cam) {
      if (cam == own_cam) continue;
      const Capsule& body = camera_capsules[static_cast<std::size_t>(2 * cam)];
      const Capsule& lens = camera_capsules[static_cast<std::size_t>(2 * cam + 1)];
      const Capsule led{led_position(cam), led_position(cam), 0.007};
      const std::array<std::pair<const Capsule*, Surf>, 3> parts{{{&body, Surf::kCamBody}, {&lens, Surf::kCamLens}, {&led, Surf::kLed}}};
      for (const auto& [cap, surf] : parts) {
        const Capsule local{cap->a - o, cap->b - o, cap->radius};
        const double t = ray_capsule(d, local);
        if (t > 0 && t < h.t) {
          const Eigen::Vector3d p = o + t * d;
          const Eigen::Vector3d ab = cap->b - cap->a;
          const double u = ab.squaredNorm() > 0 ? std::clamp((p - cap->a).dot(ab) / ab.squaredNorm(), 0.0, 1.0) : 0.0;
          h = {t, surf, (p - (cap->a + u * ab)).normalized()};
        }
      }
    }
    return h;
  }

  [[nodiscard]] Eigen::Vector3d led_position(int cam) const {
    const auto& T = rig.cameras[static_cast<std::size_t>(cam)].T_robot_camera;
    return T * Eigen::Vector3d(0.0, 0.026, -0.008);
  }

  // Wall coordinates: along (x on north/south, y on east/west) and height.
  static bool in_rect(const WallRect& w, Surf s, const Eigen::Vector3d& p, double& u, double& v) {
    const Surf want = w.wall == Wall::kNorth ? Surf::kWallN : w.wall == Wall::kSouth ? Surf::kWallS
                      : w.wall == Wall::kEast ? Surf::kWallE : Surf::kWallW;
    if (s != want) return false;
    const double along = (w.wall == Wall::kNorth || w.wall == Wall::kSouth) ? p.x() : p.y();
    u = (along - (w.along_m - w.width_m / 2)) / w.width_m;
    v = (p.z() - w.bottom_m) / (w.top_m - w.bottom_m);
    return u >= 0 && u <= 1 && v >= 0 && v <= 1;
  }

  [[nodiscard]] static Eigen::Vector3d window_normal(Wall w) {
    switch (w) {
      case Wall::kNorth: return -Eigen::Vector3d::UnitY();
      case Wall::kSouth: return Eigen::Vector3d::UnitY();
      case Wall::kEast: return -Eigen::Vector3d::UnitX();
      case Wall::kWest: return Eigen::Vector3d::UnitX();
    }
    return Eigen::Vector3d::UnitX();
  }
  [[nodiscard]] Eigen::Vector3d wall_point(const WallRect& w) const {
    const double z = 0.5 * (w.bottom_m + w.top_m);
    const RoomSpec& r = spec.room;
    switch (w.wall) {
      case Wall::kNorth: return {w.along_m, r.y_max_m, z};
      case Wall::kSouth: return {w.along_m, r.y_min_m, z};
      case Wall::kEast: return {r.x_max_m, w.along_m, z};
      case Wall::kWest: return {r.x_min_m, w.along_m, z};
    }
    return {0, 0, z};
  }

  struct Shade {
    Bgr albedo;
    std::array<double, kStaticLayers> layer{};
    int screen = -1;
    double screen_level = 0;
    std::uint8_t label = kLabelBackground;
  };

  // Albedo, texture and the per-light irradiance of a static surface point.
  [[nodiscard]] Shade shade_static(const Hit& h, const Eigen::Vector3d& p) const {
    Shade s;
    const RoomSpec& r = spec.room;
    const std::uint64_t seed = spec.seed;
    auto speckle = [&](double scale, std::uint64_t salt) {
      return 0.94 + 0.12 * hash01(seed * 31 + salt, p.x() / scale + p.z() / scale * 7.1, p.y() / scale + p.z() / scale * 3.3);
    };
    auto scaled = [](Bgr c, double f) { return Bgr{c.b * f, c.g * f, c.r * f}; };
    bool lambert = true;
    switch (h.surf) {
      case Surf::kCeiling: {
        s.albedo = r.ceiling_colour;
        // Suspended-ceiling tiles with their grid and per-tile shade.
        const double tx = (p.x() - r.x_min_m) / 0.6, ty = (p.y() - r.y_min_m) / 0.6;
        const double fx = tx - std::floor(tx), fy = ty - std::floor(ty);
        double f = 0.93 + 0.1 * hash01(seed + 1, tx, ty);
        if (fx < 0.03 || fy < 0.03) f = 0.55;
        s.albedo = scaled(s.albedo, f * speckle(0.015, 2));
        for (std::size_t i = 0; i < r.lights.size(); ++i) {
          const LightSpec& l = r.lights[i];
          const double dx = std::abs(p.x() - l.xy_m.x()), dy = std::abs(p.y() - l.xy_m.y());
          const double half = l.size_m / 2;
          if (dx <= half && dy <= half) {
            if (dx > half - 0.03 || dy > half - 0.03) {
              s.albedo = {150, 150, 150};  // panel frame
            } else {
              // Diffuser with the tube pattern faintly visible; emission follows the light's switch.
              const double tube = 0.9 + 0.1 * std::cos((p.x() - l.xy_m.x()) / l.size_m * 6 * M_PI);
              s.albedo = {250, 250, 250};
              s.layer[static_cast<std::size_t>(kLayerLight0) + i] = 4.5 * tube;
              lambert = false;
            }
          }
        }
        break;
      }
      case Surf::kFloor: {
        const double tx = p.x() / 0.5, ty = p.y() / 0.5;
        const bool odd = ((cell(tx) + cell(ty)) & 1U) != 0;
        s.albedo = scaled(r.floor_colour, (odd ? 0.85 : 1.0) * speckle(0.02, 3));
        break;
      }
      case Surf::kWallN:
      case Surf::kWallS:
      case Surf::kWallE:
      case Surf::kWallW: {
        s.albedo = scaled(r.wall_colour, speckle(0.01, 4));
        const double along = (h.surf == Surf::kWallN || h.surf == Surf::kWallS) ? p.x() : p.y();
        const std::uint64_t wall_id = static_cast<std::uint64_t>(h.surf);
        if (p.z() < 0.10) s.albedo = {50, 55, 60};  // skirting
        // Posters: a few coloured, patterned rectangles per wall (from the seed).
        for (std::uint64_t k = 0; k < 4; ++k) {
          const double c0 = unit(hash3(seed, wall_id, k * 4));
          const double along_c = (h.surf == Surf::kWallN || h.surf == Surf::kWallS)
                                     ? r.x_min_m + 0.8 + c0 * (r.x_max_m - r.x_min_m - 1.6)
                                     : r.y_min_m + 0.8 + c0 * (r.y_max_m - r.y_min_m - 1.6);
          const double w = 0.5 + 0.6 * unit(hash3(seed, wall_id, k * 4 + 1));
          const double z0 = 1.1 + 0.6 * unit(hash3(seed, wall_id, k * 4 + 2));
          const double hgt = 0.5 + 0.5 * unit(hash3(seed, wall_id, k * 4 + 3));
          if (std::abs(along - along_c) < w / 2 && p.z() > z0 && p.z() < z0 + hgt) {
            const std::uint64_t ch = hash3(seed, wall_id, k * 4 + 77);
            Bgr c{40.0 + static_cast<double>(ch & 0xff) * 0.8, 40.0 + static_cast<double>((ch >> 8) & 0xff) * 0.8,
                  40.0 + static_cast<double>((ch >> 16) & 0xff) * 0.8};
            const double blocks = hash01(ch, (along - along_c) / 0.12, (p.z() - z0) / 0.1);
            s.albedo = scaled(c, 0.6 + 0.5 * blocks);
          }
        }
        double u = 0, v = 0;
        // A door, a whiteboard.
        if (in_rect({Wall::kSouth, -2.5, 0.9, 0.0, 2.05}, h.surf, p, u, v)) s.albedo = scaled(Bgr{40, 70, 110}, speckle(0.03, 5));
        if (in_rect({Wall::kNorth, -1.0, 1.8, 0.9, 2.0}, h.surf, p, u, v)) {
          s.albedo = {235, 235, 235};
          const double line = std::fmod(v * 9.0, 1.0);
          if (line < 0.08 && hash01(seed + 9, u * 14, v * 9) > 0.4) s.albedo = {120, 60, 40};
        }
        for (std::size_t i = 0; i < r.screens.size(); ++i) {
          const ScreenSpec& sc = r.screens[i];
          if (!in_rect(sc.rect, h.surf, p, u, v)) continue;
          const double bez_u = 0.02 / sc.rect.width_m, bez_v = 0.02 / (sc.rect.top_m - sc.rect.bottom_m);
          if (u < bez_u || u > 1 - bez_u || v < bez_v || v > 1 - bez_v) {
            s.albedo = {30, 30, 30};
          } else {
            // Lines of "text" on the screen.
            const double row = (1 - v) * 12.0;
            const bool text = std::fmod(row, 1.0) < 0.45 && hash01(seed + 10 + i, u * 18, row) > 0.35;
            s.albedo = scaled(sc.colour, text ? 0.35 : 1.0);
            s.screen = static_cast<int>(i);
            s.screen_level = 2.2;
          }
        }
        for (const WallRect& w : r.windows) {
          if (!in_rect(w, h.surf, p, u, v)) continue;
          const bool mullion = std::abs(u - 0.5) < 0.02 || std::abs(v - 0.55) < 0.02 || u < 0.02 || u > 0.98 ||
                               v < 0.03 || v > 0.97;
          if (mullion) {
            s.albedo = {200, 200, 200};
          } else {
            // Sky over a skyline of buildings and trees.
            const double skyline = 0.25 + 0.25 * hash01(seed + 11, u * 9, 0.0);
            if (v < skyline) {
              s.albedo = hash01(seed + 12, u * 9, 0.0) > 0.5 ? Bgr{70, 110, 80} : Bgr{120, 125, 130};
              s.albedo = scaled(s.albedo, speckle(0.02, 13));
              s.layer[kLayerDay] = 1.6;
            } else {
              s.albedo = {255, 235, 215};
              s.layer[kLayerDay] = 2.2 + 1.5 * v;
            }
            lambert = false;
          }
        }
        break;
      }
      case Surf::kBase:
        s.albedo = h.n.z() > 0.5 ? Bgr{110, 110, 115} : spec.base.colour;
        s.label = kLabelRobot;
        break;
      case Surf::kCamBody:
        s.albedo = {240, 240, 240};
        s.label = kLabelRobot;
        break;
      case Surf::kCamLens:
        s.albedo = {40, 35, 35};
        s.label = kLabelRobot;
        break;
      case Surf::kLed:
        s.albedo = {90, 255, 90};
        s.layer[kLayerConst] = 4.0;
        s.label = kLabelRobot;
        lambert = false;
        break;
      case Surf::kNone:
        break;
    }
    if (!lambert) return s;
    const Eigen::Vector3d n = h.n;
    for (std::size_t i = 0; i < r.lights.size(); ++i) {
      const LightSpec& l = r.lights[i];
      const Eigen::Vector3d lp(l.xy_m.x(), l.xy_m.y(), r.height_m - 0.005);
      const Eigen::Vector3d v = lp - p;
      const double d2 = v.squaredNorm();
      const double dist = std::sqrt(d2);
      const double cos_s = std::max(0.0, n.dot(v) / dist);
      const double cos_l = std::max(0.0, v.z() / dist);
      const double area = l.size_m * l.size_m;
      double e = l.intensity * (2.2 * area / 0.36 * cos_s * cos_l / (d2 + 0.3) + 0.18 / (1.0 + d2 / 25.0));
      if (h.surf == Surf::kCeiling) e += l.intensity * 0.25 / (1.0 + d2 / 0.6);  // halo around the panel
      s.layer[static_cast<std::size_t>(kLayerLight0) + i] = e;
    }
    double day = 0.25;
    for (const WallRect& w : r.windows) {
      const Eigen::Vector3d wp = wall_point(w);
      const Eigen::Vector3d v = wp - p;
      const double d2 = v.squaredNorm();
      const double dist = std::sqrt(d2);
      const double cos_s = std::max(0.0, n.dot(v) / dist);
      const double cos_w = std::max(0.0, -window_normal(w.wall).dot(v) / dist);
      day += 1.2 * w.width_m * (w.top_m - w.bottom_m) * cos_s * cos_w / (d2 + 0.5);
    }
    s.layer[kLayerDay] = day;
    if (s.screen >= 0) {
      // Screens are dark glass: they reflect little room light, their own emission dominates.
      for (auto& v : s.layer) v *= 0.15;
    }
    return s;
  }

  void build_pose_cache(int cam, PoseCache& pc) {
    CameraCache& cc = cams[static_cast<std::size_t>(cam)];
    pc.albedo = cv::Mat3b(height, width, cv::Vec3b(0, 0, 0));
    pc.labels = cv::Mat1b(height, width, std::uint8_t{0});
    const std::size_t n_lights = spec.room.lights.size();
    for (std::size_t l = 0; l < static_cast<std::size_t>(kStaticLayers); ++l) {
      if (l >= static_cast<std::size_t>(kLayerLight0) + n_lights) continue;
      pc.layer[l] = cv::Mat1b(height, width, std::uint8_t{0});
    }
    for (std::size_t i = 0; i < spec.room.screens.size(); ++i) {
      pc.screen[i] = cv::Mat1b(height, width, std::uint8_t{0});
      pc.screen_rect[i] = {width, height, 0, 0};
    }
    const Eigen::Matrix3d R = pc.T_robot_camera.linear();
    const Eigen::Vector3d o = pc.T_robot_camera.translation();
    for (int y = 0; y < height; ++y) {
      for (int x = cc.span[static_cast<std::size_t>(y)][0]; x < cc.span[static_cast<std::size_t>(y)][1]; ++x) {
        const std::size_t idx = static_cast<std::size_t>(y) * static_cast<std::size_t>(width) + static_cast<std::size_t>(x);
        const Eigen::Vector3d rc(cc.ray[3 * idx], cc.ray[3 * idx + 1], cc.ray[3 * idx + 2]);
        if (rc.squaredNorm() < 0.5) continue;
        const Eigen::Vector3d d = R * rc;
        const Hit h = intersect_static(o, d, cam);
        if (h.surf == Surf::kNone) continue;
        const Shade s = shade_static(h, o + h.t * d);
        pc.albedo(y, x) = cv::Vec3b(sat_u8(static_cast<float>(s.albedo.b)), sat_u8(static_cast<float>(s.albedo.g)),
                                    sat_u8(static_cast<float>(s.albedo.r)));
        pc.labels(y, x) = s.label;
        for (std::size_t l = 0; l < static_cast<std::size_t>(kStaticLayers); ++l) {
          if (pc.layer[l].empty()) continue;
          pc.layer[l](y, x) = sat_u8(static_cast<float>(s.layer[l]) * kLayerScale);
        }
        if (s.screen >= 0) {
          const auto si = static_cast<std::size_t>(s.screen);
          pc.screen[si](y, x) = sat_u8(static_cast<float>(s.screen_level) * kLayerScale);
          Rect& rr = pc.screen_rect[si];
          rr.x0 = std::min(rr.x0, x);
          rr.y0 = std::min(rr.y0, y);
          rr.x1 = std::max(rr.x1, x + 1);
          rr.y1 = std::max(rr.y1, y + 1);
        }
      }
    }
  }

  // ---------------------------------------------------------------- dynamic bodies
  // Conservative pixel rectangle of a camera-frame capsule: the image of its bounding sphere's cone.
  [[nodiscard]] Rect capsule_rect(const vision::Kb4CameraD& model, const Capsule& c) const {
    const Eigen::Vector3d m = 0.5 * (c.a + c.b);
    const double rho = 0.5 * (c.b - c.a).norm() + c.radius;
    const double dist = m.norm();
    const Rect full{0, 0, width, height};
    if (dist <= rho * 1.0001) return full;
    const double alpha = std::asin(rho / dist);
    const Eigen::Vector3d u = m / dist;
    const Eigen::Vector3d e1 = u.unitOrthogonal();
    const Eigen::Vector3d e2 = u.cross(e1);
    const double tmax = model.params().max_incidence * (1.0 - 1e-9);
    const bool contains_axis = std::acos(std::clamp(u.z(), -1.0, 1.0)) < alpha;
    double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
    auto add_dir = [&](double theta, double phi) {
      const Eigen::Vector3d dir(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), std::cos(theta));
      const auto px = model.project(dir);
      if (!px) return;
      x0 = std::min(x0, px->x());
      y0 = std::min(y0, px->y());
      x1 = std::max(x1, px->x());
      y1 = std::max(y1, px->y());
    };
    constexpr int kN = 48;
    int clamped = 0;
    double prev_phi = 0;
    bool prev_clamped = false;
    for (int k = 0; k <= kN; ++k) {
      const double a = 2 * M_PI * k / kN;
      const Eigen::Vector3d dir = std::cos(alpha) * u + std::sin(alpha) * (std::cos(a) * e1 + std::sin(a) * e2);
      const double theta = std::atan2(std::hypot(dir.x(), dir.y()), dir.z());
      const double phi = std::atan2(dir.y(), dir.x());
      const bool cl = theta > tmax;
      if (cl) ++clamped;
      add_dir(std::min(theta, tmax), phi);
      if (cl && prev_clamped) {
        // Between two clamped samples the visible edge follows the image circle: sample that arc.
        double dphi = std::remainder(phi - prev_phi, 2 * M_PI);
        for (int j = 1; j < 8; ++j) add_dir(tmax, prev_phi + dphi * j / 8.0);
      }
      prev_phi = phi;
      prev_clamped = cl;
    }
    if (clamped == kN + 1 && !contains_axis) return Rect{};  // wholly outside the field of view
    if (contains_axis) add_dir(0.0, 0.0);
    if (x1 < x0) return Rect{};
    Rect r;
    r.x0 = std::max(0, static_cast<int>(std::floor(x0)) - 2);
    r.y0 = std::max(0, static_cast<int>(std::floor(y0)) - 2);
    r.x1 = std::min(width, static_cast<int>(std::ceil(x1)) + 3);
    r.y1 = std::min(height, static_cast<int>(std::ceil(y1)) + 3);
    return r;
  }

  void make_prim(const Eigen::Isometry3d& T_cam_robot, const vision::Kb4CameraD& model, const Capsule& cr,
                 Material mat, std::array<float, 3> colour, std::uint8_t label, std::uint8_t owner,
                 ClothingPattern pattern, std::uint32_t salt, Prim& p) const {
    const Capsule c{T_cam_robot * cr.a, T_cam_robot * cr.b, cr.radius};
    const Eigen::Vector3d ba = c.b - c.a;
    const double baba = ba.squaredNorm();
    const double baoa = -ba.dot(c.a);
    const double oaoa = c.a.squaredNorm();
    const double r2 = c.radius * c.radius;
    p.ax = static_cast<float>(c.a.x());
    p.ay = static_cast<float>(c.a.y());
    p.az = static_cast<float>(c.a.z());
    p.bax = static_cast<float>(ba.x());
    p.bay = static_cast<float>(ba.y());
    p.baz = static_cast<float>(ba.z());
    p.baba = static_cast<float>(baba);
    p.baoa = static_cast<float>(baoa);
    p.c_cyl = static_cast<float>(baba * oaoa - baoa * baoa - r2 * baba);
    p.r2 = static_cast<float>(r2);
    p.aa_r2 = static_cast<float>(oaoa - r2);
    p.bb_r2 = static_cast<float>(c.b.squaredNorm() - r2);
    p.inv_r = static_cast<float>(1.0 / c.radius);
    p.len = static_cast<float>(std::sqrt(baba));
    const Eigen::Vector3d axis = baba > 1e-12 ? Eigen::Vector3d(ba / std::sqrt(baba)) : Eigen::Vector3d::UnitZ();
    const Eigen::Vector3d u = axis.unitOrthogonal();
    const Eigen::Vector3d v = axis.cross(u);
    p.ux = static_cast<float>(u.x());
    p.uy = static_cast<float>(u.y());
    p.uz = static_cast<float>(u.z());
    p.vx = static_cast<float>(v.x());
    p.vy = static_cast<float>(v.y());
    p.vz = static_cast<float>(v.z());
    p.colour = colour;
    p.label = label;
    p.owner = owner;
    p.material = mat;
    p.pattern = pattern;
    p.salt = salt;
    p.rect = capsule_rect(model, c);
  }

  static std::array<float, 3> to_f(const Bgr& c) {
    return {static_cast<float>(c.b), static_cast<float>(c.g), static_cast<float>(c.r)};
  }

  int build_prims(int cam, const Eigen::Isometry3d& T_robot_cam, const SceneState& st) {
    const Eigen::Isometry3d T_cam_robot = T_robot_cam.inverse();
    const auto& model = cams[static_cast<std::size_t>(cam)].calib.model;
    int n = 0;
    for (int i = 0; i < kArmCapsules; ++i) {
      const bool housing = i == 1 || i == 3;
      make_prim(T_cam_robot, model, st.arm[static_cast<std::size_t>(i)], housing ? Material::kRobotJoint : Material::kRobot,
                housing ? std::array<float, 3>{190, 160, 135} : to_f(spec.arm.colour), kLabelRobot, 0,
                ClothingPattern::kPlain, static_cast<std::uint32_t>(i), prims[static_cast<std::size_t>(n)]);
      ++n;
    }
    for (int k = 0; k < st.n_people; ++k) {
      const PersonSpec& ps = people[static_cast<std::size_t>(st.spec_index[static_cast<std::size_t>(k)])].spec();
      for (const BodyPart& part : st.people[static_cast<std::size_t>(k)].parts) {
        std::array<float, 3> col{};
        switch (part.material) {
          case Material::kShirt: col = to_f(ps.shirt); break;
          case Material::kTrousers: col = to_f(ps.trousers); break;
          case Material::kSkin: col = to_f(ps.skin); break;
          case Material::kHair: col = to_f(ps.hair); break;
          default: col = {40, 42, 45}; break;
        }
        make_prim(T_cam_robot, model, part.capsule, part.material, col, kLabelPerson, static_cast<std::uint8_t>(k + 1),
                  ps.pattern, static_cast<std::uint32_t>(ps.id * 64 + n), prims[static_cast<std::size_t>(n)]);
        ++n;
      }
    }
    return n;
  }

  // Ray-casts one capsule over its rectangle with a depth test, shading the pixels it wins.
  void raster_prim(const Prim& p, const CameraCache& cc, const Eigen::Vector3f& up, const Lighting& L,
                   const std::int8_t* noise_base, RenderedCamera& out) {
    const std::size_t W = static_cast<std::size_t>(width);
    for (int y = p.rect.y0; y < p.rect.y1; ++y) {
      const auto& sp = cc.span[static_cast<std::size_t>(y)];
      const int xa = std::max(p.rect.x0, sp[0]), xb = std::min(p.rect.x1, sp[1]);
      cv::Vec3b* img = out.image.ptr<cv::Vec3b>(y);
      std::uint8_t* lab = out.labels.ptr<std::uint8_t>(y);
      std::uint8_t* own = out.person_index.ptr<std::uint8_t>(y);
      for (int x = xa; x < xb; ++x) {
        const std::size_t idx = static_cast<std::size_t>(y) * W + static_cast<std::size_t>(x);
        const float* d = &cc.ray[3 * idx];
        const float da = p.ax * d[0] + p.ay * d[1] + p.az * d[2];  // d . a
        const float bard = p.bax * d[0] + p.bay * d[1] + p.baz * d[2];
        float t = -1.0f;
        const float qa = p.baba - bard * bard;
        const float qb = -p.baba * da - p.baoa * bard;  // baba (d . oa) - baoa (ba . d), oa = -a
        const float h = qb * qb - qa * p.c_cyl;
        if (qa > 1e-12f && h >= 0.0f) {
          const float tc = (-qb - std::sqrt(h)) / qa;
          const float yy = p.baoa + tc * bard;
          if (yy > 0.0f && yy < p.baba) t = tc;
        }
        if (t <= 0.0f) {
          // End spheres: |t d - c|^2 = r^2 with t = d.c -/+ sqrt((d.c)^2 - |c|^2 + r^2).
          const float ha = da * da - p.aa_r2;
          if (ha >= 0.0f) {
            const float ta = da - std::sqrt(ha);
            if (ta > 0.0f) t = ta;
          }
          const float db = da + bard;
          const float hb = db * db - p.bb_r2;
          if (hb >= 0.0f) {
            const float tb = db - std::sqrt(hb);
            if (tb > 0.0f && (t <= 0.0f || tb < t)) t = tb;
          }
        }
        if (t <= 0.0f || t >= depth[idx]) continue;
        depth[idx] = t;
        // Surface point, its axis parameter and normal.
        const float px = t * d[0], py = t * d[1], pz = t * d[2];
        const float rel = ((px - p.ax) * p.bax + (py - p.ay) * p.bay + (pz - p.az) * p.baz);
        const float hh = p.baba > 0.0f ? std::clamp(rel / p.baba, 0.0f, 1.0f) : 0.0f;
        const float nx = (px - (p.ax + hh * p.bax)) * p.inv_r;
        const float ny = (py - (p.ay + hh * p.bay)) * p.inv_r;
        const float nz = (pz - (p.az + hh * p.baz)) * p.inv_r;
        const float nu = nx * up.x() + ny * up.y() + nz * up.z();
        float shade = 0.52f + 0.30f * nu + 0.12f * (1.0f - nu * nu);
        // Texture: along the axis (metres) and around it (metres of arc).
        const float s_m = hh * p.len;
        const float ang = std::atan2(nx * p.vx + ny * p.vy + nz * p.vz, nx * p.ux + ny * p.uy + nz * p.uz);
        const float arc = ang * std::sqrt(p.r2);
        float tex = 1.0f;
        switch (p.material) {
          case Material::kShirt:
          case Material::kTrousers: {
            const auto ci = static_cast<std::uint64_t>(static_cast<std::int64_t>(std::floor(s_m / 0.012f)));
            const auto cj = static_cast<std::uint64_t>(static_cast<std::int64_t>(std::floor(arc / 0.012f)));
            tex = 0.92f + 0.16f * static_cast<float>(unit(hash3(p.salt, ci, cj)));
            if (p.material == Material::kShirt && p.pattern != ClothingPattern::kPlain) {
              const auto band = static_cast<std::int64_t>(std::floor(s_m / 0.05f));
              const auto col = static_cast<std::int64_t>(std::floor((arc + 1.0f) / 0.05f));
              const bool dark = p.pattern == ClothingPattern::kStripes ? (band & 1) != 0 : ((band + col) & 1) != 0;
              if (dark) tex *= 0.55f;
            }
            break;
          }
          case Material::kHair: {
            const auto ci = static_cast<std::uint64_t>(static_cast<std::int64_t>(std::floor(arc / 0.004f)));
            tex = 0.8f + 0.4f * static_cast<float>(unit(hash3(p.salt, ci, 7)));
            break;
          }
          case Material::kRobot:
            // Darker joint rings at the link ends, as on the PA10's covers.
            if (s_m < 0.025f || s_m > p.len - 0.025f) tex = 0.6f;
            shade += 0.1f;
            break;
          default:
            break;
        }
        const std::int8_t* nz8 = noise_base + 3 * idx;
        const float k = shade * tex;
        img[x] = cv::Vec3b(sat_u8(p.colour[0] * k * L.dynamic[0] + static_cast<float>(nz8[0] + kBlackLevel)),
                           sat_u8(p.colour[1] * k * L.dynamic[1] + static_cast<float>(nz8[1] + kBlackLevel)),
                           sat_u8(p.colour[2] * k * L.dynamic[2] + static_cast<float>(nz8[2] + kBlackLevel)));
        lab[x] = p.label;
        own[x] = p.owner;
      }
    }
  }

  // Static background of one camera in one pose under this frame's lighting, with sensor noise.
  void compose_background(const CameraCache& cc, const PoseCache& pc, const Lighting& L, const std::int8_t* noise_base,
                          cv::Mat3b& image) {
    const int W = width;
    float* e0 = erow.data();
    float* e1 = e0 + W;
    float* e2 = e1 + W;
    std::array<int, kStaticLayers> active{};
    int n_active = 0;
    for (int l = 0; l < kStaticLayers; ++l) {
      const auto& w = L.w[static_cast<std::size_t>(l)];
      if (!pc.layer[static_cast<std::size_t>(l)].empty() && (w[0] != 0.0f || w[1] != 0.0f || w[2] != 0.0f))
        active[static_cast<std::size_t>(n_active++)] = l;
    }
    const float inv = 1.0f / kLayerScale;
    for (int y = 0; y < height; ++y) {
      const auto& sp = cc.span[static_cast<std::size_t>(y)];
      const int xa = sp[0], xb = sp[1];
      for (int x = xa; x < xb; ++x) {
        e0[x] = L.ambient[0];
        e1[x] = L.ambient[1];
        e2[x] = L.ambient[2];
      }
      for (int k = 0; k < n_active; ++k) {
        const auto l = static_cast<std::size_t>(active[static_cast<std::size_t>(k)]);
        const std::uint8_t* s = pc.layer[l].ptr<std::uint8_t>(y);
        const float w0 = L.w[l][0] * inv, w1 = L.w[l][1] * inv, w2 = L.w[l][2] * inv;
        for (int x = xa; x < xb; ++x) {
          const float v = static_cast<float>(s[x]);
          e0[x] += w0 * v;
          e1[x] += w1 * v;
          e2[x] += w2 * v;
        }
      }
      for (std::size_t i = 0; i < spec.room.screens.size(); ++i) {
        const Rect& r = pc.screen_rect[i];
        if (y < r.y0 || y >= r.y1) continue;
        const std::uint8_t* s = pc.screen[i].ptr<std::uint8_t>(y);
        const float w0 = L.screen_w[i][0] * inv, w1 = L.screen_w[i][1] * inv, w2 = L.screen_w[i][2] * inv;
        for (int x = r.x0; x < r.x1; ++x) {
          const float v = static_cast<float>(s[x]);
          e0[x] += w0 * v;
          e1[x] += w1 * v;
          e2[x] += w2 * v;
        }
      }
      const std::uint8_t* a = pc.albedo.ptr<std::uint8_t>(y);
      std::uint8_t* o = image.ptr<std::uint8_t>(y);
      const std::int8_t* nz = noise_base + 3 * static_cast<std::size_t>(y) * static_cast<std::size_t>(W);
      for (int x = 0; x < xa; ++x)
        for (int c = 0; c < 3; ++c) o[3 * x + c] = sat_u8(static_cast<float>(kBlackLevel + nz[3 * x + c]));
      for (int x = xa; x < xb; ++x) {
        const int i = 3 * x;
        o[i] = sat_u8(static_cast<float>(a[i]) * e0[x] + static_cast<float>(kBlackLevel + nz[i]));
        o[i + 1] = sat_u8(static_cast<float>(a[i + 1]) * e1[x] + static_cast<float>(kBlackLevel + nz[i + 1]));
        o[i + 2] = sat_u8(static_cast<float>(a[i + 2]) * e2[x] + static_cast<float>(kBlackLevel + nz[i + 2]));
      }
      for (int x = xb; x < W; ++x)
        for (int c = 0; c < 3; ++c) o[3 * x + c] = sat_u8(static_cast<float>(kBlackLevel + nz[3 * x + c]));
    }
  }

  [[nodiscard]] std::uint64_t noise_offset(int cam, std::int64_t f) const {
    return hash3(spec.seed, 300 + static_cast<std::uint64_t>(cam), static_cast<std::uint64_t>(f)) % kNoiseSlack;
  }
  // A real sensor's noise never repeats bit for bit. Two consecutive frames at one offset (1 in 65536) gave two
  // identical images of a static or covered scene, which the diagnostics rightly call a frozen camera (a soak's
  // unexplained 0x1002 under a cover): a frame never takes its predecessor's offset. (It can still meet the
  // predecessor's shifted one if three offsets in a row coincide, about 1 in 2^32.)
  [[nodiscard]] const std::int8_t* noise_for(int cam, std::int64_t f) const {
    std::uint64_t off = noise_offset(cam, f);
    if (f > 0 && off == noise_offset(cam, f - 1)) off = (off + 1) % kNoiseSlack;
    return noise.data() + off;
  }

  void render_camera(int cam, std::int64_t content_frame, const SceneState& st, RenderedCamera& out,
                     Eigen::Isometry3d& T_true) {
    const CameraCache& cc = cams[static_cast<std::size_t>(cam)];
    const int pose = shake_pose(cam, content_frame);
    const PoseCache& pc = cc.poses[static_cast<std::size_t>(pose)];
    T_true = pc.T_robot_camera;
    const Lighting L = lighting_at(st.t);
    const std::int8_t* nz = noise_for(cam, content_frame);
    compose_background(cc, pc, L, nz, out.image);
    pc.labels.copyTo(out.labels);
    zero(out.person_index);
    std::fill(depth.begin(), depth.end(), std::numeric_limits<float>::infinity());
    const int n = build_prims(cam, pc.T_robot_camera, st);
    const Eigen::Vector3f up = (pc.T_robot_camera.linear().transpose() * Eigen::Vector3d::UnitZ()).cast<float>();
    for (int i = 0; i < n; ++i) {
      const Prim& p = prims[static_cast<std::size_t>(i)];
      if (!p.rect.empty()) raster_prim(p, cc, up, L, nz, out);
    }
  }

  void fill_truth(std::int64_t f, const SceneState& st, FrameTruth& truth) const {
    truth.frame = f;
    truth.timestamp = MonoTime::from_ns(static_cast<std::int64_t>(std::llround(static_cast<double>(f) * 1e9 / spec.fps)));
    truth.joint_rad = st.q;
    truth.people.clear();
    truth.events.clear();
    truth.min_distance_m = std::numeric_limits<double>::infinity();
    for (int k = 0; k < st.n_people; ++k) {
      const PersonPose& pp = st.people[static_cast<std::size_t>(k)];
      PersonTruth pt;
      pt.id = people[static_cast<std::size_t>(st.spec_index[static_cast<std::size_t>(k)])].spec().id;
      pt.position_m = pp.position;
      pt.speed_mps = pp.speed_mps;
      ClosestPoints best;
      best.distance = std::numeric_limits<double>::infinity();
      for (const BodyPart& part : pp.parts) {
        auto consider = [&](const ClosestPoints& c) {
          if (c.distance < best.distance) best = c;
        };
        if (spec.base.shape == BaseShape::kBox) {
          consider(capsule_box(part.capsule, Box{{-spec.base.length_m / 2, -spec.base.width_m / 2, 0.0},
                                                 {spec.base.length_m / 2, spec.base.width_m / 2, spec.base.height_m}}));
        } else {
          consider(capsule_cylinder(part.capsule, Cylinder{{0, 0}, spec.base.radius_m, 0.0, spec.base.height_m}));
        }
        for (const Capsule& c : st.arm) consider(capsule_capsule(part.capsule, c));
        for (const Capsule& c : camera_capsules) consider(capsule_capsule(part.capsule, c));
      }
      pt.min_distance_m = best.distance;
      pt.nearest_point_m = best.on_first;
      truth.min_distance_m = std::min(truth.min_distance_m, best.distance);
      truth.people.push_back(pt);
    }
    const double t = st.t;
    for (int cam = 0; cam < 2; ++cam) {
      double start = 0;
      truth.camera_covered[static_cast<std::size_t>(cam)] = fault_active(cam, CameraFault::kCover, t, nullptr);
      truth.camera_frozen[static_cast<std::size_t>(cam)] = fault_active(cam, CameraFault::kFreeze, t, &start);
      truth.camera_hung[static_cast<std::size_t>(cam)] = fault_active(cam, CameraFault::kHang, t, nullptr);
      truth.camera_stopped[static_cast<std::size_t>(cam)] =
          fault_active(cam, CameraFault::kStop, t, nullptr) || truth.camera_hung[static_cast<std::size_t>(cam)];
      truth.content_frame[static_cast<std::size_t>(cam)] =
          truth.camera_frozen[static_cast<std::size_t>(cam)] ? std::min(f, frame_at(start)) : f;
      truth.T_robot_camera_true[static_cast<std::size_t>(cam)] =
          cams[static_cast<std::size_t>(cam)].poses[static_cast<std::size_t>(shake_pose(cam, truth.content_frame[static_cast<std::size_t>(cam)]))].T_robot_camera;
    }
    auto lo = std::lower_bound(events.begin(), events.end(), f,
                               [](const std::pair<std::int64_t, std::string>& e, std::int64_t v) { return e.first < v; });
    for (; lo != events.end() && lo->first == f; ++lo) truth.events.push_back(lo->second);
  }
};

// -------------------------------------------------------------------- public
Simulator::Simulator(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Simulator::Simulator(Simulator&&) noexcept = default;
Simulator& Simulator::operator=(Simulator&&) noexcept = default;
Simulator::~Simulator() = default;

Expected<Simulator, SimError> Simulator::create(const ScenarioSpec& spec) {
  auto bad = [](SimErrc c, std::string m) { return unexpected(SimError{c, std::move(m)}); };
  if (!(spec.fps > 0 && spec.fps <= 240)) return bad(SimErrc::kBadScenario, "fps must be in (0, 240]");
  if (!(spec.duration_s > 0)) return bad(SimErrc::kBadScenario, "duration_s must be positive");
  if (spec.people.size() > static_cast<std::size_t>(kMaxPeople)) return bad(SimErrc::kTooManyObjects, "too many people");
  if (spec.room.lights.size() > static_cast<std::size_t>(kMaxLights)) return bad(SimErrc::kTooManyObjects, "too many lights");
  if (spec.room.screens.size() > static_cast<std::size_t>(kMaxScreens)) return bad(SimErrc::kTooManyObjects, "too many screens");
  if (spec.room.windows.size() > static_cast<std::size_t>(kMaxWindows)) return bad(SimErrc::kTooManyObjects, "too many windows");
  if (spec.shake.poses < 0 || spec.shake.poses > 7) return bad(SimErrc::kBadScenario, "shake.poses must be in [0, 7]");
  if (spec.shake.poses > 0 && !(spec.shake.hold_s > 0)) return bad(SimErrc::kBadScenario, "shake.hold_s must be positive");
  for (const auto& p : spec.people) {
    if (p.path.empty()) return bad(SimErrc::kBadScenario, "person " + std::to_string(p.id) + " has no path");
    for (std::size_t i = 1; i < p.path.size(); ++i)
      if (!(p.path[i].speed_mps > 0)) return bad(SimErrc::kBadScenario, "person " + std::to_string(p.id) + ": speed must be positive");
  }
  for (std::size_t i = 1; i < spec.arm.trajectory.size(); ++i)
    if (!(spec.arm.trajectory[i].t_s > spec.arm.trajectory[i - 1].t_s))
      return bad(SimErrc::kBadScenario, "arm trajectory times must increase");
  for (const auto& f : spec.camera_faults)
    if (f.camera < 0 || f.camera > 1) return bad(SimErrc::kBadScenario, "camera fault: camera must be 0 or 1");
  const RoomSpec& r = spec.room;
  const double half_b = spec.rig.baseline_m / 2;
  const double reach = std::abs(spec.rig.centre_m.x()) + std::abs(spec.rig.centre_m.y()) + half_b;
  if (!(r.x_min_m < -reach && r.x_max_m > reach && r.y_min_m < -reach && r.y_max_m > reach &&
        r.height_m > spec.rig.height_m + 0.3))
    return bad(SimErrc::kBadScenario, "the room must contain the robot and its cameras");

  auto impl = std::make_unique<Impl>();
  Impl& m = *impl;
  m.spec = spec;
  const IntrinsicsSpec& in = spec.rig.intrinsics;
  vision::Kb4Params<double> kp;
  kp.fx = in.fx;
  kp.fy = in.fy;
  kp.cx = in.cx;
  kp.cy = in.cy;
  kp.k = in.k;
  kp.max_incidence = in.max_incidence_deg * kDeg;
  kp.width = in.width;
  kp.height = in.height;
  const vision::Kb4CameraD model(kp);
  if (auto err = model.validate()) return bad(SimErrc::kBadCamera, "camera intrinsics are not usable (non-monotonic or bad values)");
  m.width = in.width;
  m.height = in.height;
  m.frames = static_cast<std::int64_t>(std::llround(spec.duration_s * spec.fps));
  const double yaw = spec.rig.yaw_deg * kDeg;
  const Eigen::Matrix3d Ryaw = rpy(0, 0, yaw);
  for (int cam = 0; cam < 2; ++cam) {
    auto& c = m.rig.cameras[static_cast<std::size_t>(cam)];
    c.model = model;
    const double sx = cam == 0 ? half_b : -half_b;
    const Eigen::Vector3d centre(spec.rig.centre_m.x(), spec.rig.centre_m.y(), spec.rig.height_m);
    const auto& e = spec.rig.mount_rpy_deg[static_cast<std::size_t>(cam)];
    c.T_robot_camera = Eigen::Isometry3d::Identity();
    c.T_robot_camera.linear() = Ryaw * rpy(e[0] * kDeg, e[1] * kDeg, e[2] * kDeg);
    c.T_robot_camera.translation() = centre + Ryaw * Eigen::Vector3d(sx, 0.0, 0.0);
    const Eigen::Vector3d ctr = c.T_robot_camera.translation();
    m.camera_capsules.push_back({ctr - Eigen::Vector3d(0, 0, 0.065), ctr - Eigen::Vector3d(0, 0, 0.035), 0.03});
    m.camera_capsules.push_back({ctr - Eigen::Vector3d(0, 0, 0.005), ctr - Eigen::Vector3d(0, 0, 0.005), 0.016});
  }
  // Shake: small rotations about random axes, mostly tilt (the base rocks), a little roll about the axis.
  std::mt19937_64 rng(spec.seed ^ 0x5eedULL);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  m.shake_rot[0] = Eigen::Matrix3d::Identity();
  for (int k = 1; k <= spec.shake.poses; ++k) {
    Eigen::Vector3d axis(uni(rng), uni(rng), 0.3 * uni(rng));
    if (axis.norm() < 1e-6) axis = Eigen::Vector3d::UnitX();
    const double ang = spec.shake.amplitude_deg * kDeg * (0.5 + 0.5 * std::abs(uni(rng)));
    m.shake_rot[static_cast<std::size_t>(k)] = Eigen::AngleAxisd(ang, axis.normalized()).toRotationMatrix();
  }
  const std::size_t npx = static_cast<std::size_t>(m.width) * static_cast<std::size_t>(m.height);
  for (std::size_t i = 0; i < spec.people.size(); ++i) m.people.emplace_back(spec.people[i]);
  for (int cam = 0; cam < 2; ++cam) {
    CameraCache& cc = m.cams[static_cast<std::size_t>(cam)];
    cc.calib = m.rig.cameras[static_cast<std::size_t>(cam)];
    cc.ray.assign(3 * npx, 0.0f);
    cc.span.assign(static_cast<std::size_t>(m.height), {0, 0});
    for (int y = 0; y < m.height; ++y) {
      int first = m.width, last = -1;
      for (int x = 0; x < m.width; ++x) {
        const auto ray = model.unproject(Eigen::Vector2d(x, y));
        if (!ray) continue;
        const std::size_t idx = static_cast<std::size_t>(y) * static_cast<std::size_t>(m.width) + static_cast<std::size_t>(x);
        for (int k = 0; k < 3; ++k) cc.ray[3 * idx + static_cast<std::size_t>(k)] = static_cast<float>((*ray)[k]);
        first = std::min(first, x);
        last = std::max(last, x);
      }
      cc.span[static_cast<std::size_t>(y)] = last >= first ? std::array<int, 2>{first, last + 1} : std::array<int, 2>{0, 0};
    }
    const int n_poses = spec.shake.amplitude_deg > 0 ? spec.shake.poses + 1 : 1;
    cc.poses.resize(static_cast<std::size_t>(n_poses));
    for (int k = 0; k < n_poses; ++k) {
      PoseCache& pc = cc.poses[static_cast<std::size_t>(k)];
      pc.T_robot_camera = cc.calib.T_robot_camera;
      pc.T_robot_camera.linear() = cc.calib.T_robot_camera.linear() * m.shake_rot[static_cast<std::size_t>(k)];
      m.build_pose_cache(cam, pc);
    }
  }
  // Noise table: Gaussian, clipped at 4 sigma; frames read it at a pseudo-random offset.
  m.noise.resize(3 * npx + kNoiseSlack);
  std::normal_distribution<double> gauss(0.0, spec.noise.sigma_dn);
  const double lim = 4.0 * spec.noise.sigma_dn;
  for (auto& v : m.noise) v = static_cast<std::int8_t>(std::lround(std::clamp(gauss(rng), -lim, lim)));
  // Events.
  for (const auto& p : m.people)
    for (const auto& e : p.events()) m.events.emplace_back(m.frame_at(e.t_s), e.text);
  for (std::size_t i = 0; i < spec.room.lights.size(); ++i) {
    for (const auto& iv : spec.room.lights[i].off_intervals_s) {
      m.events.emplace_back(m.frame_at(iv[0]), "light " + std::to_string(i + 1) + " off");
      m.events.emplace_back(m.frame_at(iv[1]), "light " + std::to_string(i + 1) + " on");
    }
  }
  for (const auto& f : spec.camera_faults) {
    const std::string cam = "cam " + std::to_string(f.camera);
    const char* on = f.kind == CameraFault::kCover    ? " covered"
                     : f.kind == CameraFault::kFreeze ? " frozen"
                     : f.kind == CameraFault::kStop   ? " stopped"
                                                      : " driver hung";
    const char* off = f.kind == CameraFault::kCover    ? " uncovered"
                      : f.kind == CameraFault::kFreeze ? " unfrozen"
                                                       : " delivering again";
    m.events.emplace_back(m.frame_at(f.start_s), cam + on);
    m.events.emplace_back(m.frame_at(f.end_s), cam + off);
  }
  std::stable_sort(m.events.begin(), m.events.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  m.depth.assign(npx, 0.0f);
  m.erow.assign(3 * static_cast<std::size_t>(m.width), 0.0f);
  return Simulator(std::move(impl));
}

void Simulator::allocate(std::array<RenderedCamera, 2>& out, FrameTruth& truth) const {
  for (auto& c : out) {
    c.image.create(impl_->height, impl_->width);
    c.labels.create(impl_->height, impl_->width);
    c.person_index.create(impl_->height, impl_->width);
  }
  truth.people.reserve(static_cast<std::size_t>(kMaxPeople));
  truth.events.reserve(32);
}

void Simulator::truth(std::int64_t frame, FrameTruth& truth) const {
  SAFETYD_ENFORCE(frame >= 0, "frame index must not be negative");
  SceneState st;
  impl_->scene_at(frame, st);
  impl_->fill_truth(frame, st, truth);
}

void Simulator::render(std::int64_t frame, std::array<RenderedCamera, 2>& out, FrameTruth& truth) {
  SAFETYD_ENFORCE(frame >= 0, "frame index must not be negative");
  Impl& m = *impl_;
  for (const auto& c : out) {
    SAFETYD_ENFORCE(c.image.rows == m.height && c.image.cols == m.width && c.image.isContinuous(),
                    "output image not allocated (call allocate())");
    SAFETYD_ENFORCE(c.labels.rows == m.height && c.labels.cols == m.width, "label image not allocated");
    SAFETYD_ENFORCE(c.person_index.rows == m.height && c.person_index.cols == m.width, "index image not allocated");
  }
  m.scene_at(frame, m.state_now);
  m.fill_truth(frame, m.state_now, truth);
  for (int cam = 0; cam < 2; ++cam) {
    const auto ci = static_cast<std::size_t>(cam);
    RenderedCamera& rc = out[ci];
    if (truth.camera_covered[ci]) {
      const std::int8_t* nz = m.noise_for(cam, frame);
      std::uint8_t* o = rc.image.ptr<std::uint8_t>(0);
      const std::size_t n = 3 * static_cast<std::size_t>(m.width) * static_cast<std::size_t>(m.height);
      for (std::size_t i = 0; i < n; ++i) o[i] = sat_u8(static_cast<float>(kCoveredLevel) + 0.5f * static_cast<float>(nz[i]));
      zero(rc.labels);
      zero(rc.person_index);
      continue;
    }
    const std::int64_t cf = truth.content_frame[ci];
    if (cf == frame) {
      m.render_camera(cam, frame, m.state_now, rc, truth.T_robot_camera_true[ci]);
    } else {
      // Frozen: the stale frame's content; its person indices are mapped to this frame's people by id.
      m.scene_at(cf, m.state_old);
      m.render_camera(cam, cf, m.state_old, rc, truth.T_robot_camera_true[ci]);
      std::array<std::uint8_t, 256> lut{};
      for (int k = 0; k < m.state_old.n_people; ++k) {
        const int id = m.people[static_cast<std::size_t>(m.state_old.spec_index[static_cast<std::size_t>(k)])].spec().id;
        for (std::size_t j = 0; j < truth.people.size(); ++j)
          if (truth.people[j].id == id) lut[static_cast<std::size_t>(k + 1)] = static_cast<std::uint8_t>(j + 1);
      }
      for (int y = 0; y < m.height; ++y) {
        std::uint8_t* p = rc.person_index.ptr<std::uint8_t>(y);
        for (int x = 0; x < m.width; ++x) p[x] = lut[p[x]];
      }
    }
    // Visible pixels per person.
    std::array<int, 256> hist{};
    for (int y = 0; y < m.height; ++y) {
      const std::uint8_t* p = rc.person_index.ptr<std::uint8_t>(y);
      for (int x = 0; x < m.width; ++x) ++hist[p[x]];
    }
    for (std::size_t j = 0; j < truth.people.size(); ++j) truth.people[j].visible_pixels[ci] = hist[j + 1];
  }
}

std::int64_t Simulator::frame_count() const { return impl_->frames; }
double Simulator::fps() const { return impl_->spec.fps; }
MonoTime Simulator::timestamp(std::int64_t frame) const {
  return MonoTime::from_ns(static_cast<std::int64_t>(std::llround(static_cast<double>(frame) * 1e9 / impl_->spec.fps)));
}
const vision::StereoRig& Simulator::rig() const { return impl_->rig; }
const ScenarioSpec& Simulator::spec() const { return impl_->spec; }

}  // namespace safetyd::sim
