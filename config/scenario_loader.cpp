#include "config/scenario_loader.hpp"

#include <cmath>
#include <memory>
#include <set>

namespace safetyd::config {

namespace {

constexpr double kDeg = M_PI / 180.0;

sim::Bgr colour(TableReader& t, std::string_view key, const sim::Bgr& def) {
  const auto v = t.number_array(key, "8-bit B,G,R", std::vector<double>{def.b, def.g, def.r}, {0.0, 255.0}, 3, 3);
  if (v.size() != 3) return def;
  return {v[0], v[1], v[2]};
}

sim::Wall wall(TableReader& t, std::string_view key, sim::Wall def) {
  const char* names[] = {"north", "south", "east", "west"};
  const std::string s = t.string(key, std::string(names[static_cast<int>(def)]), {"north", "south", "east", "west"});
  if (s == "north") return sim::Wall::kNorth;
  if (s == "south") return sim::Wall::kSouth;
  if (s == "east") return sim::Wall::kEast;
  return sim::Wall::kWest;
}

sim::WallRect wall_rect(TableReader& t, const sim::WallRect& def, double room_height) {
  sim::WallRect r;
  r.wall = wall(t, "wall", def.wall);
  r.along_m = t.number("along_m", "m", def.along_m, {-50.0, 50.0});
  r.width_m = t.number("width_m", "m", def.width_m, {0.05, 20.0});
  r.bottom_m = t.number("bottom_m", "m", def.bottom_m, {0.0, 10.0});
  r.top_m = t.number("top_m", "m", def.top_m, {0.05, 10.0});
  if (!(r.top_m > r.bottom_m)) t.fail("top_m", ConfigErrc::kCrossField, "top_m must be above bottom_m");
  if (r.top_m > room_height) t.fail("top_m", ConfigErrc::kCrossField, "top_m is above the ceiling (room.height_m)");
  return r;
}

// Flat list of [off, on) pairs, increasing.
std::vector<std::array<double, 2>> intervals(TableReader& t, std::string_view key) {
  const auto v = t.number_array(key, "s", std::vector<double>{}, {0.0, 1e6}, 0, 64);
  std::vector<std::array<double, 2>> out;
  if (v.size() % 2 != 0) {
    t.fail(key, ConfigErrc::kBadValue, "expects pairs: [off_s, on_s, off_s, on_s, ...]");
    return out;
  }
  for (std::size_t i = 0; i + 1 < v.size(); i += 2) {
    if (!(v[i + 1] > v[i]) || (i > 0 && !(v[i] >= v[i - 1]))) {
      t.fail(key, ConfigErrc::kBadValue, "times must increase: [off_s, on_s, off_s, on_s, ...]");
      return {};
    }
    out.push_back({v[i], v[i + 1]});
  }
  return out;
}

void read_rig(TableReader& t, sim::RigSpec& rig) {
  rig.baseline_m = t.number("baseline_m", "m", rig.baseline_m, {0.05, 2.0});
  rig.height_m = t.number("height_m", "m", rig.height_m, {0.1, 2.0});
  rig.yaw_deg = t.number("yaw_deg", "deg", rig.yaw_deg, {-180.0, 180.0});
  const auto c = t.number_array("centre_m", "m", std::vector<double>{rig.centre_m.x(), rig.centre_m.y()}, {-2.0, 2.0}, 2, 2);
  if (c.size() == 2) rig.centre_m = {c[0], c[1]};
  for (int cam = 0; cam < 2; ++cam) {
    const std::string key = "mount_rpy_deg_cam" + std::to_string(cam);
    auto& e = rig.mount_rpy_deg[static_cast<std::size_t>(cam)];
    const auto v = t.number_array(key, "deg", std::vector<double>{e[0], e[1], e[2]}, {-10.0, 10.0}, 3, 3);
    if (v.size() == 3) e = {v[0], v[1], v[2]};
  }
  if (auto in = t.table("intrinsics", false)) {
    auto& i = rig.intrinsics;
    i.width = static_cast<int>(in->integer("width", "px", i.width, {64, 4096}));
    i.height = static_cast<int>(in->integer("height", "px", i.height, {64, 4096}));
    i.fx = in->number("fx", "px", i.fx, {10.0, 5000.0});
    i.fy = in->number("fy", "px", i.fy, {10.0, 5000.0});
    i.cx = in->number("cx", "px", i.cx, {0.0, 4096.0});
    i.cy = in->number("cy", "px", i.cy, {0.0, 4096.0});
    const auto k = in->number_array("k", "", std::vector<double>(i.k.begin(), i.k.end()), {-1.0, 1.0}, 4, 4);
    if (k.size() == 4) i.k = {k[0], k[1], k[2], k[3]};
    i.max_incidence_deg = in->number("max_incidence_deg", "deg", i.max_incidence_deg, {30.0, 110.0});
    in->finish();
  }
}

void read_base(TableReader& t, sim::BaseSpec& b) {
  const std::string shape = t.string("shape", std::string(b.shape == sim::BaseShape::kBox ? "box" : "cylinder"),
                                     {"box", "cylinder"});
  b.shape = shape == "box" ? sim::BaseShape::kBox : sim::BaseShape::kCylinder;
  b.length_m = t.number("length_m", "m", b.length_m, {0.1, 3.0});
  b.width_m = t.number("width_m", "m", b.width_m, {0.1, 3.0});
  b.radius_m = t.number("radius_m", "m", b.radius_m, {0.05, 1.5});
  b.height_m = t.number("height_m", "m", b.height_m, {0.05, 1.5});
  b.colour = colour(t, "colour", b.colour);
}

void read_arm(TableReader& t, sim::ArmSpec& a) {
  const auto m = t.number_array("mount_m", "m", std::vector<double>{a.mount_m.x(), a.mount_m.y(), a.mount_m.z()},
                                {-2.0, 2.0}, 3, 3);
  if (m.size() == 3) a.mount_m = {m[0], m[1], m[2]};
  const auto r = t.number_array("radius_m", "m", std::vector<double>(a.radius_m.begin(), a.radius_m.end()),
                                {0.01, 0.3}, 5, 5);
  if (r.size() == 5) a.radius_m = {r[0], r[1], r[2], r[3], r[4]};
  a.tool_length_m = t.number("tool_length_m", "m", a.tool_length_m, {0.0, 0.5});
  a.loop = t.boolean("loop", a.loop);
  a.colour = colour(t, "colour", a.colour);
  auto wps = t.table_array("waypoint", 64);
  if (!wps.empty()) {
    a.trajectory.clear();
    for (auto& w : wps) {
      sim::JointWaypoint jw;
      jw.t_s = w.number("t_s", "s", std::nullopt, {0.0, 1e5});
      const auto q = w.number_array("q_deg", "deg", std::nullopt, {-180.0, 180.0}, 7, 7);
      for (std::size_t i = 0; i < 7 && i < q.size(); ++i) jw.q_rad[i] = q[i] * kDeg;
      // Joint limits of the PA10-7C (pa10-7c.md; the unlisted ones conservatively).
      static constexpr std::array<double, 7> kLimitDeg{177, 94, 174, 137, 255, 165, 255};
      for (std::size_t i = 0; i < 7 && i < q.size(); ++i)
        if (std::abs(q[i]) > kLimitDeg[i])
          w.fail("q_deg", ConfigErrc::kOutOfRange, "joint " + std::to_string(i + 1) + " beyond its limit of +-" +
                                                       std::to_string(static_cast<int>(kLimitDeg[i])) + " deg");
      if (!a.trajectory.empty() && !(jw.t_s > a.trajectory.back().t_s))
        w.fail("t_s", ConfigErrc::kCrossField, "waypoint times must increase");
      a.trajectory.push_back(jw);
      w.finish();
    }
  }
}

void read_room(TableReader& t, sim::RoomSpec& r) {
  r.x_min_m = t.number("x_min_m", "m", r.x_min_m, {-50.0, -0.5});
  r.x_max_m = t.number("x_max_m", "m", r.x_max_m, {0.5, 50.0});
  r.y_min_m = t.number("y_min_m", "m", r.y_min_m, {-50.0, -0.5});
  r.y_max_m = t.number("y_max_m", "m", r.y_max_m, {0.5, 50.0});
  r.height_m = t.number("height_m", "m", r.height_m, {2.0, 10.0});
  r.wall_colour = colour(t, "wall_colour", r.wall_colour);
  r.ceiling_colour = colour(t, "ceiling_colour", r.ceiling_colour);
  r.floor_colour = colour(t, "floor_colour", r.floor_colour);
  r.ambient = t.number("ambient", "", r.ambient, {0.0, 2.0});
  auto lights = t.table_array("light", 8);
  if (!lights.empty()) {
    r.lights.clear();
    for (auto& l : lights) {
      sim::LightSpec s;
      s.xy_m = {l.number("x_m", "m", std::nullopt, {-50.0, 50.0}), l.number("y_m", "m", std::nullopt, {-50.0, 50.0})};
      s.size_m = l.number("size_m", "m", s.size_m, {0.1, 3.0});
      s.intensity = l.number("intensity", "", s.intensity, {0.0, 5.0});
      s.flicker_depth = l.number("flicker_depth", "", s.flicker_depth, {0.0, 1.0});
      s.flicker_hz = l.number("flicker_hz", "Hz", s.flicker_hz, {0.0, 15.0});
      s.off_intervals_s = intervals(l, "off_s");
      l.finish();
      r.lights.push_back(s);
    }
  }
  // The room's light switch: every light is off during these intervals (in addition to its own).
  if (auto sw = t.table("switch", false)) {
    const auto iv = intervals(*sw, "off_s");
    for (auto& l : r.lights) l.off_intervals_s.insert(l.off_intervals_s.end(), iv.begin(), iv.end());
    sw->finish();
  }
  auto windows = t.table_array("window", 8);
  if (!windows.empty()) {
    r.windows.clear();
    for (auto& w : windows) {
      r.windows.push_back(wall_rect(w, sim::WallRect{sim::Wall::kEast, 0.0, 1.4, 0.9, 2.2}, r.height_m));
      w.finish();
    }
  }
  auto screens = t.table_array("screen", 8);
  if (!screens.empty()) {
    r.screens.clear();
    for (auto& s : screens) {
      sim::ScreenSpec sc;
      sc.rect = wall_rect(s, sc.rect, r.height_m);
      sc.colour = colour(s, "colour", sc.colour);
      sc.blink_period_s = s.number("blink_period_s", "s", sc.blink_period_s, {0.1, 1000.0});
      sc.duty = s.number("duty", "", sc.duty, {0.0, 1.0});
      sc.phase_s = s.number("phase_s", "s", sc.phase_s, {0.0, 1000.0});
      s.finish();
      r.screens.push_back(sc);
    }
  }
}

bool inside_room(const sim::RoomSpec& r, double x, double y) {
  return x > r.x_min_m + 0.25 && x < r.x_max_m - 0.25 && y > r.y_min_m + 0.25 && y < r.y_max_m - 0.25;
}

bool inside_base(const sim::BaseSpec& b, double x, double y, double margin) {
  if (b.shape == sim::BaseShape::kBox) return std::abs(x) < b.length_m / 2 + margin && std::abs(y) < b.width_m / 2 + margin;
  return std::hypot(x, y) < b.radius_m + margin;
}

void read_person(TableReader& t, const sim::ScenarioSpec& s, sim::PersonSpec& p) {
  p.id = static_cast<int>(t.integer("id", "", std::nullopt, {1, 99}));
  p.height_m = t.number("height_m", "m", p.height_m, {1.0, 2.2});
  p.start_s = t.number("start_s", "s", p.start_s, {0.0, 1e5});
  p.leave_at_end = t.boolean("leave_at_end", p.leave_at_end);
  p.shirt = colour(t, "shirt", p.shirt);
  p.trousers = colour(t, "trousers", p.trousers);
  p.skin = colour(t, "skin", p.skin);
  p.hair = colour(t, "hair", p.hair);
  const std::string pat = t.string("pattern", std::string("plain"), {"plain", "stripes", "checks"});
  p.pattern = pat == "stripes" ? sim::ClothingPattern::kStripes
              : pat == "checks" ? sim::ClothingPattern::kChecks : sim::ClothingPattern::kPlain;
  auto wps = t.table_array("waypoint", 64);
  if (wps.empty()) t.fail("waypoint", ConfigErrc::kMissingKey, "a person needs at least one [[person.waypoint]]");
  for (auto& w : wps) {
    sim::PersonWaypoint pw;
    pw.xy_m = {w.number("x_m", "m", std::nullopt, {-50.0, 50.0}), w.number("y_m", "m", std::nullopt, {-50.0, 50.0})};
    pw.speed_mps = w.number("speed_mps", "m/s", pw.speed_mps, {0.3, 2.0});
    pw.wait_s = w.number("wait_s", "s", pw.wait_s, {0.0, 1e5});
    if (!inside_room(s.room, pw.xy_m.x(), pw.xy_m.y()))
      w.fail("x_m", ConfigErrc::kCrossField, "waypoint is outside the room (or within 0.25 m of a wall)");
    // A body centre closer than its own half-width to the base would put the person inside the robot.
    if (inside_base(s.base, pw.xy_m.x(), pw.xy_m.y(), 0.25))
      w.fail("x_m", ConfigErrc::kCrossField, "waypoint is inside (or within 0.25 m of) the robot base");
    p.path.push_back(pw);
    w.finish();
  }
}

Expected<sim::ScenarioSpec, ConfigError> read(const toml::table& table, const std::string& name) {
  auto ctx = std::make_shared<ReadContext>();
  ctx->file = name;
  TableReader root(table, ctx);
  require_version(root, kScenarioVersion);
  sim::ScenarioSpec s = sim::default_scenario();
  s.name = root.string("name", std::string(""));
  s.description = root.string("description", std::string(""));
  s.seed = static_cast<std::uint64_t>(root.integer("seed", "", 1, {0, 1'000'000'000}));
  s.duration_s = root.number("duration_s", "s", s.duration_s, {1.0, 3600.0});
  s.fps = root.number("fps", "Hz", s.fps, {1.0, 120.0});
  if (auto t = root.table("rig", false)) {
    read_rig(*t, s.rig);
    t->finish();
  }
  if (auto t = root.table("base", false)) {
    read_base(*t, s.base);
    t->finish();
  }
  if (auto t = root.table("arm", false)) {
    read_arm(*t, s.arm);
    t->finish();
  }
  if (auto t = root.table("room", false)) {
    read_room(*t, s.room);
    t->finish();
  }
  if (auto t = root.table("daylight", false)) {
    s.daylight.level = t->number("level", "", s.daylight.level, {0.0, 5.0});
    s.daylight.variation = t->number("variation", "", s.daylight.variation, {0.0, 1.0});
    s.daylight.period_s = t->number("period_s", "s", s.daylight.period_s, {1.0, 1e6});
    t->finish();
  }
  if (auto t = root.table("noise", false)) {
    s.noise.sigma_dn = t->number("sigma_dn", "DN", s.noise.sigma_dn, {0.0, 20.0});
    t->finish();
  }
  if (auto t = root.table("shake", false)) {
    s.shake.amplitude_deg = t->number("amplitude_deg", "deg", s.shake.amplitude_deg, {0.0, 1.0});
    s.shake.poses = static_cast<int>(t->integer("poses", "", s.shake.poses, {0, 7}));
    s.shake.hold_s = t->number("hold_s", "s", s.shake.hold_s, {0.01, 10.0});
    t->finish();
  }
  std::set<int> ids;
  for (auto& p : root.table_array("person", 8)) {
    sim::PersonSpec ps;
    read_person(p, s, ps);
    if (!ids.insert(ps.id).second) p.fail("id", ConfigErrc::kCrossField, "person ids must be unique");
    p.finish();
    s.people.push_back(ps);
  }
  for (auto& f : root.table_array("camera_fault", 16)) {
    sim::CameraFaultSpec cf;
    cf.camera = static_cast<int>(f.integer("camera", "", std::nullopt, {0, 1}));
    const std::string kind = f.string("kind", std::nullopt, {"cover", "freeze", "stop", "hang"});
    cf.kind = kind == "cover"    ? sim::CameraFault::kCover
              : kind == "freeze" ? sim::CameraFault::kFreeze
              : kind == "stop"   ? sim::CameraFault::kStop
                                 : sim::CameraFault::kHang;
    cf.start_s = f.number("start_s", "s", std::nullopt, {0.0, 1e5});
    cf.end_s = f.number("end_s", "s", std::nullopt, {0.0, 1e5});
    if (!(cf.end_s > cf.start_s)) f.fail("end_s", ConfigErrc::kCrossField, "end_s must be after start_s");
    f.finish();
    s.camera_faults.push_back(cf);
  }
  root.finish();
  if (auto e = first_error(*ctx); !e) return unexpected(e.error());
  return s;
}

}  // namespace

Expected<sim::ScenarioSpec, ConfigError> load_scenario_string(std::string_view text, const std::string& name) {
  auto t = parse_toml_string(text, name);
  if (!t) return unexpected(t.error());
  return read(*t, name);
}

Expected<sim::ScenarioSpec, ConfigError> load_scenario(const std::string& path) {
  auto t = parse_toml_file(path);
  if (!t) return unexpected(t.error());
  return read(*t, path);
}

}  // namespace safetyd::config
