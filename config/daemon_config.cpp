#include "config/daemon_config.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <set>
#include <sstream>

namespace safetyd::config {
namespace {

// Canonical text of every value read (key -> value), the input of the checksum.
using Canon = std::map<std::string, std::string>;
// Keys declared without a default (for the schema listing: "(required)" versus an empty default).
using Required = std::set<std::string>;

std::string canon_double(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

std::string canon_string(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

Duration ms(double v) { return Duration{std::llround(v * 1e6)}; }
double to_ms(Duration d) { return static_cast<double>(d.count()) * 1e-6; }

std::string fmt_ms(Duration d) {
  std::ostringstream s;
  s << to_ms(d) << " ms";
  return s.str();
}

// A TableReader that also records the canonical value of every key it reads, and that treats an absent table
// as empty (so that defaults apply and the schema is complete), without letting that empty table report errors.
class Section {
 public:
  Section(TableReader reader, std::string prefix, Canon* canon, Required* required)
      : r_(std::move(reader)), prefix_(std::move(prefix)), canon_(canon), required_(required) {}

  double num(std::string_view key, std::string_view unit, std::optional<double> def, Range<double> range) {
    if (!def) required_->insert(dotted(key));
    const double v = r_.number(key, unit, def, range);
    record(key, canon_double(v));
    return v;
  }
  Duration millis(std::string_view key, std::optional<double> def, Range<double> range) {
    return ms(num(key, "ms", def, range));
  }
  std::int64_t integer(std::string_view key, std::string_view unit, std::optional<std::int64_t> def,
                       Range<std::int64_t> range) {
    if (!def) required_->insert(dotted(key));
    const std::int64_t v = r_.integer(key, unit, def, range);
    record(key, std::to_string(v));
    return v;
  }
  int int32(std::string_view key, std::string_view unit, std::optional<std::int64_t> def, Range<std::int64_t> range) {
    return static_cast<int>(integer(key, unit, def, range));
  }
  bool boolean(std::string_view key, std::optional<bool> def) {
    if (!def) required_->insert(dotted(key));
    const bool v = r_.boolean(key, def);
    record(key, v ? "true" : "false");
    return v;
  }
  std::string str(std::string_view key, std::optional<std::string> def,
                  std::initializer_list<std::string_view> allowed = {}) {
    if (!def) required_->insert(dotted(key));
    std::string v = r_.string(key, std::move(def), allowed);
    record(key, canon_string(v));
    return v;
  }
  std::vector<double> array(std::string_view key, std::string_view unit, std::optional<std::vector<double>> def,
                            Range<double> range, std::size_t min_len, std::size_t max_len) {
    if (!def) required_->insert(dotted(key));
    std::vector<double> v = r_.number_array(key, unit, std::move(def), range, min_len, max_len);
    std::string c = "[";
    for (std::size_t i = 0; i < v.size(); ++i) c += (i ? "," : "") + canon_double(v[i]);
    record(key, c + "]");
    return v;
  }

  // An absent table reads as empty in a scratch context whose errors are dropped: optional tables have a
  // default for every key, and a required table's absence is already reported by TableReader::table().
  Section sub(std::string_view key, bool required) {
    if (required) required_->insert(dotted(key));
    auto t = r_.table(key, required);
    if (t) return Section(std::move(*t), dotted(key), canon_, required_);
    return scratch(dotted(key), canon_);
  }

  // Calls fn(Section&) for each [[key]] entry. With no entries, fn still runs once on an empty scratch entry so
  // that the schema lists the entry's keys; that result is dropped.
  template <class F>
  auto each(std::string_view key, std::size_t max_len, F fn) {
    using R = decltype(fn(std::declval<Section&>()));
    std::vector<R> out;
    std::vector<TableReader> entries = r_.table_array(key, max_len);
    for (std::size_t i = 0; i < entries.size(); ++i) {
      Section s(std::move(entries[i]), dotted(key) + "[" + std::to_string(i) + "]", canon_, required_);
      out.push_back(fn(s));
      s.finish();
    }
    if (entries.empty()) {
      Canon dropped;
      Section s = scratch(dotted(key) + "[0]", &dropped);
      (void)fn(s);
      s.finish();
    }
    return out;
  }

  void fail(std::string_view key, std::string message) {
    r_.fail(key, ConfigErrc::kCrossField, std::move(message));
  }
  void finish() {
    r_.finish();
    if (scratch_) {
      // Keep the schema the scratch reader collected; drop its errors.
      auto& dst = *main_ctx_;
      for (auto& e : scratch_->schema) dst.schema.push_back(e);
      scratch_->schema.clear();
    }
  }
  [[nodiscard]] const std::string& prefix() const { return prefix_; }
  [[nodiscard]] bool present() const { return !scratch_; }

 private:
  Section scratch(std::string prefix, Canon* canon) {
    static const toml::table kEmpty;
    auto ctx = std::make_shared<ReadContext>();
    ctx->file = r_.context()->file;
    Section s(TableReader(kEmpty, ctx, prefix), prefix, canon, required_);
    s.scratch_ = ctx;
    s.main_ctx_ = main_ctx_ ? main_ctx_ : r_.context();
    return s;
  }
  [[nodiscard]] std::string dotted(std::string_view key) const {
    return prefix_.empty() ? std::string(key) : prefix_ + "." + std::string(key);
  }
  void record(std::string_view key, std::string value) { (*canon_)[dotted(key)] = std::move(value); }

  TableReader r_;
  std::string prefix_;
  Canon* canon_;
  Required* required_;
  std::shared_ptr<ReadContext> scratch_;   // set when this section stands for an absent table
  std::shared_ptr<ReadContext> main_ctx_;  // where a scratch section's schema goes
};

std::string resolve(const std::string& base_dir, const std::string& p) {
  if (p.empty() || base_dir.empty()) return p;
  std::filesystem::path path(p);
  if (path.is_absolute()) return p;
  return (std::filesystem::path(base_dir) / path).lexically_normal().string();
}

CameraSourceKind source_kind(const std::string& s) {
  if (s == "v4l2") return CameraSourceKind::kV4l2;
  if (s == "replay") return CameraSourceKind::kReplay;
  if (s == "cdnet") return CameraSourceKind::kCdnet;
  return CameraSourceKind::kSim;
}

void read_cameras(Section& s, CamerasConfig& c, const std::string& base_dir) {
  const std::string src = s.str("source", std::nullopt, {"v4l2", "sim", "replay", "cdnet"});
  c.source = source_kind(src);
  const bool source_ok = !src.empty();  // an invalid source is reported once; no checks that depend on it
  c.fps = s.num("fps", "1/s", 30.0, {1.0, 120.0});
  c.width = s.int32("width", "px", 640, {16, 4096});
  c.height = s.int32("height", "px", 480, {16, 4096});
  c.max_stereo_skew = s.millis("max_stereo_skew_ms", 10.0, {0.1, 100.0});
  c.scenario = resolve(base_dir, s.str("scenario", ""));
  c.realtime = s.boolean("realtime", true);
  c.sim_render_fifo_priority = s.int32("sim_render_fifo_priority", "", 0, {0, 99});
  c.sim_time_scale = s.num("sim_time_scale", "", 1.0, {1.0, 20.0});
  if (source_ok && c.sim_time_scale != 1.0 && (c.source != CameraSourceKind::kSim || !c.realtime)) {
    // Live cameras run at their own rate; unpaced evaluation has no wall schedule to scale.
    s.fail("sim_time_scale", "a time scale other than 1 needs source \"sim\" with realtime = true");
  }
  c.baseline_m = s.num("baseline_m", "m", 0.40, {0.0, 5.0});
  if (c.baseline_m < 0.05) {
    s.fail("baseline_m", "the stereo baseline must be > 0.05 m (got " + canon_double(c.baseline_m) +
                             " m): without it there is no depth");
  }
  auto cams = s.each("camera", 2, [&](Section& e) {
    CameraEntry ce;
    ce.name = e.str("name", "camera");
    ce.device = e.str("device", "");
    ce.calibration = resolve(base_dir, e.str("calibration", ""));
    ce.folder = resolve(base_dir, e.str("folder", ""));
    const bool needs_device = source_ok && c.source == CameraSourceKind::kV4l2;
    const bool needs_folder =
        source_ok && (c.source == CameraSourceKind::kReplay || c.source == CameraSourceKind::kCdnet);
    if (needs_device && ce.device.empty()) e.fail("device", "source \"" + src + "\" needs a device path");
    if (needs_folder && ce.folder.empty()) e.fail("folder", "source \"" + src + "\" needs a frame folder");
    if (source_ok && c.source != CameraSourceKind::kSim && ce.calibration.empty()) {
      e.fail("calibration", "source \"" + src + "\" needs a calibration file (only the simulator knows its rig)");
    }
    return ce;
  });
  if (cams.size() == 2) {
    c.camera = {cams[0], cams[1]};
    if (cams[0].name == cams[1].name) s.fail("camera", "the two cameras need distinct names");
    if (!cams[0].device.empty() && cams[0].device == cams[1].device) {
      s.fail("camera", "both cameras name the same device " + cams[0].device);
    }
  } else {
    s.fail("camera", "exactly two [[cameras.camera]] entries are needed, found " + std::to_string(cams.size()));
  }
  if (source_ok && c.source == CameraSourceKind::kSim && c.scenario.empty()) {
    s.fail("scenario", "source \"sim\" needs a scenario file");
  }
}

void read_timing(Section& s, TimingConfig& t, const CamerasConfig& cams) {
  t.frame_period = s.millis("frame_period_ms", std::nullopt, {1.0, 1000.0});
  t.processing_deadline = s.millis("processing_deadline_ms", std::nullopt, {1.0, 1000.0});
  t.deadline_frames = s.int32("deadline_frames", "frames", 2, {1, 4});
  t.output_cycle = s.millis("output_cycle_ms", 20.0, {1.0, 100.0});
  t.sct = s.millis("sct_ms", 50.0, {5.0, 1000.0});
  t.srvt = s.millis("srvt_ms", 10.0, {1.0, 100.0});
  if (!s.present()) return;
  const double camera_period_ms = 1000.0 / cams.fps;
  if (std::abs(to_ms(t.frame_period) - camera_period_ms) > 0.02 * camera_period_ms) {
    s.fail("frame_period_ms", "frame period " + fmt_ms(t.frame_period) + " does not match cameras.fps " +
                                  canon_double(cams.fps) + " (" + canon_double(camera_period_ms) + " ms), 2% allowed");
  }
  if (t.processing_deadline >= t.frame_period * t.deadline_frames) {
    s.fail("processing_deadline_ms", "processing deadline " + fmt_ms(t.processing_deadline) +
                                         " must be below frame period x deadline_frames = " +
                                         fmt_ms(t.frame_period * t.deadline_frames) +
                                         " or the pipeline falls behind the cameras");
  }
  if (t.output_cycle >= t.sct) {
    s.fail("output_cycle_ms", "output cycle " + fmt_ms(t.output_cycle) + " must be below the SCT " + fmt_ms(t.sct) +
                                  ": the arm controller would time out between two commands");
  }
  if (t.srvt > t.output_cycle) {
    s.fail("srvt_ms", "SRVT " + fmt_ms(t.srvt) + " must not exceed the output cycle " + fmt_ms(t.output_cycle) +
                          " (the inverted copy belongs to its own cycle)");
  }
}

void read_perception(Section& s, PerceptionConfig& p, const CamerasConfig& cams, const std::string& base_dir) {
  p.reference_file = resolve(base_dir, s.str("reference_file", ""));
  p.k_sigma = s.num("k_sigma", "sigma", 3.0, {1.0, 10.0});
  p.sigma_floor_dn = s.num("sigma_floor_dn", "DN", 2.0, {0.5, 50.0});
  p.global_change_fraction = s.num("global_change_fraction", "fraction", 0.5, {0.05, 1.0});
  p.min_blob_px = s.int32("min_blob_px", "px", 40, {1, 1'000'000});
  p.max_blob_px = s.int32("max_blob_px", "px", 307'200, {1, 16'777'216});
  p.occlusion_time = s.millis("occlusion_time_ms", 2000.0, {0.0, 5000.0});
  p.phase1_frames = s.int32("phase1_frames", "frames", 60, {1, 1000});
  p.position_uncertainty_m = s.num("position_uncertainty_m", "m", 0.15, {0.0, 1.0});
  p.detection_capability_mm = s.num("detection_capability_mm", "mm", 200.0, {14.0, 2000.0});
  if (p.min_blob_px >= p.max_blob_px) {
    s.fail("min_blob_px", "min_blob_px " + std::to_string(p.min_blob_px) + " must be below max_blob_px " +
                              std::to_string(p.max_blob_px));
  }
  if (static_cast<std::int64_t>(p.max_blob_px) > static_cast<std::int64_t>(cams.width) * cams.height) {
    s.fail("max_blob_px", "max_blob_px " + std::to_string(p.max_blob_px) + " exceeds the image (" +
                              std::to_string(cams.width) + "x" + std::to_string(cams.height) + ")");
  }
}

void read_robot(Section& s, RobotConfig& r) {
  r.base_length_m = s.num("base_length_m", "m", 0.70, {0.05, 5.0});
  r.base_width_m = s.num("base_width_m", "m", 0.60, {0.05, 5.0});
  r.base_height_m = s.num("base_height_m", "m", 0.45, {0.0, 3.0});
  auto mount = s.array("arm_mount_m", "m", std::vector<double>{0.0, 0.0, 0.45}, {-3.0, 3.0}, 3, 3);
  if (mount.size() == 3) r.arm_mount_m = {mount[0], mount[1], mount[2]};
  auto radii = s.array("link_radius_m", "m", std::vector<double>{0.10, 0.09, 0.08, 0.065, 0.05}, {0.0, 0.5}, 5, 5);
  if (radii.size() == 5) r.link_radius_m = {radii[0], radii[1], radii[2], radii[3], radii[4]};
  r.tool_length_m = s.num("tool_length_m", "m", 0.12, {0.0, 1.0});
  r.human_speed_mps = s.num("human_speed_mps", "m/s", 1.6, {0.1, 5.0});
  r.arm_reaction = s.millis("arm_reaction_ms", 20.0, {0.0, 1000.0});
  r.position_uncertainty_m = s.num("position_uncertainty_m", "m", 0.02, {0.0, 0.5});
  r.speed_levels = s.each("speed_level", kMaxSpeedLevels, [](Section& e) {
    SpeedLevelConfig l;
    l.level = e.int32("level", "", std::nullopt, {0, static_cast<std::int64_t>(kMaxSpeedLevels) - 1});
    l.max_tcp_speed_mps = e.num("max_tcp_speed_mps", "m/s", std::nullopt, {0.0, 5.0});
    l.stop_time = e.millis("stop_time_ms", std::nullopt, {1.0, 5000.0});
    l.stop_distance_m = e.num("stop_distance_m", "m", std::nullopt, {0.0, 3.0});
    return l;
  });
  if (s.present() && r.speed_levels.empty()) {
    s.fail("speed_level", "at least one [[robot.speed_level]] (stop time and distance) is needed");
  }
  std::set<int> seen;
  for (const auto& l : r.speed_levels) {
    if (!seen.insert(l.level).second) s.fail("speed_level", "speed level " + std::to_string(l.level) + " is declared twice");
  }
  // Levels are indices 0..N-1 (as the arm controller reports them): a gap would be a level without stop data.
  if (!seen.empty() && (*seen.begin() != 0 || *seen.rbegin() != static_cast<int>(seen.size()) - 1)) {
    s.fail("speed_level", "speed levels must be numbered 0.." + std::to_string(seen.size() - 1) + " without gaps");
  }
  for (const auto& l : r.speed_levels) {
    const double reach = l.max_tcp_speed_mps * static_cast<double>(l.stop_time.count()) * 1e-9;
    if (l.stop_distance_m > reach + 1e-9) {
      s.fail("speed_level", "speed level " + std::to_string(l.level) + ": stop distance " +
                                canon_double(l.stop_distance_m) + " m exceeds speed x stop time = " +
                                canon_double(reach) + " m (inconsistent stop data)");
    }
  }
}

void read_zones(Section& s, ZonesConfig& z, const RobotConfig& robot, const DaemonConfig& sofar) {
  z.hysteresis_m = s.num("hysteresis_m", "m", 0.05, {0.0, 0.5});
  z.min_stop_time = s.millis("min_stop_time_ms", 500.0, {80.0, 60000.0});
  z.restart = s.str("restart", "manual", {"manual", "automatic"}) == "automatic" ? RestartMode::kAutomatic
                                                                                 : RestartMode::kManual;
  z.auto_restart_clear_time = s.millis("auto_restart_clear_ms", 2000.0, {0.0, 600000.0});
  z.height_min_m = s.num("height_min_m", "m", 0.0, {-0.5, 3.0});
  z.height_max_m = s.num("height_max_m", "m", 2.5, {0.1, 5.0});
  if (z.restart == RestartMode::kAutomatic && z.auto_restart_clear_time < z.min_stop_time) {
    s.fail("auto_restart_clear_ms", "automatic restart needs the field clear for at least min_stop_time_ms (" +
                                        fmt_ms(z.min_stop_time) + "), got " + fmt_ms(z.auto_restart_clear_time));
  }
  // A start without an operator's reset must rest on a workspace verified empty. Without a commissioning
  // reference the model starts from the first frame: a person who stands still from power-on is learnt as
  // background and the field reads clear (seen in the HIL: RUN with a person 1.5-1.9 m from the arm, docs/hil.md).
  // So live cameras with automatic restart need the reference; "manual" leaves the start to an operator who sees
  // the workspace (ISO 13849-1 5.2.2, ISO 13855 restart). Simulated and replayed sources are test inputs.
  if (z.restart == RestartMode::kAutomatic && sofar.cameras.source == CameraSourceKind::kV4l2 &&
      sofar.perception.reference_file.empty()) {
    s.fail("restart", "automatic restart with live cameras needs a commissioning reference "
                      "(perception.reference_file, recorded by safety-eval reference): without one a person standing "
                      "still from power-on is learnt as background; use restart = \"manual\" or commission a reference");
  }
  if (z.height_min_m >= z.height_max_m) {
    s.fail("height_max_m", "height_max_m must be above height_min_m");
  }
  std::set<int> levels;
  for (const auto& l : robot.speed_levels) levels.insert(l.level);
  const double hysteresis = z.hysteresis_m;
  std::set<int> used;
  z.field_sets = s.each("field_set", kMaxFieldSets, [&](Section& e) {
    FieldSetConfig f;
    f.name = e.str("name", std::nullopt);
    f.speed_level = e.int32("speed_level", "", std::nullopt, {0, static_cast<std::int64_t>(kMaxSpeedLevels) - 1});
    f.protective_m = e.num("protective_m", "m", std::nullopt, {0.1, 10.0});
    f.warning_m = e.num("warning_m", "m", std::nullopt, {0.1, 15.0});
    f.slow_speed_percent = e.int32("slow_speed_percent", "%", 30, {1, 99});
    if (!e.present()) return f;
    // The protective field must be at least the minimum separation (ISO 13855 and ISO/TS 15066, safety/
    // separation.hpp) for the stop data of its speed level and the declared response times.
    if (levels.count(f.speed_level) > 0 && static_cast<int>(levels.size()) - 1 == *levels.rbegin()) {
      const safety::SeparationConfig sep = to_separation_config(sofar);
      if (auto v = safety::validate_separation_config(sep); !v) {
        e.fail("speed_level", v.error().message);
      } else if (auto t = safety::minimum_separation(sep, static_cast<std::uint8_t>(f.speed_level)); !t) {
        e.fail("speed_level", t.error().message);
      } else if (f.protective_m < t->required_m) {
        e.fail("protective_m", "protective field " + canon_double(f.protective_m) +
                                   " m is smaller than the minimum separation: " + safety::describe(*t));
      }
    }
    if (f.warning_m <= f.protective_m + hysteresis) {
      e.fail("warning_m", "warning field " + canon_double(f.warning_m) + " m must lie outside the protective field " +
                              canon_double(f.protective_m) + " m plus the hysteresis " + canon_double(hysteresis) +
                              " m");
    }
    if (!levels.empty() && levels.count(f.speed_level) == 0) {
      e.fail("speed_level", "speed level " + std::to_string(f.speed_level) +
                                " has no [[robot.speed_level]] entry (stop time and distance unknown)");
    }
    if (!used.insert(f.speed_level).second) {
      e.fail("speed_level", "speed level " + std::to_string(f.speed_level) + " already selects another field set");
    }
    return f;
  });
  if (s.present() && z.field_sets.empty()) {
    s.fail("field_set", "at least one [[zones.field_set]] is needed");
  }
}

void read_outputs(Section& s, OutputsConfig& o) {
  o.stdout_sink = s.boolean("stdout", false);
  Section can = s.sub("can", false);
  o.can.enabled = can.boolean("enabled", false);
  o.can.interface = can.str("interface", "can0");
  // CANopen SRDO identifier range; normal frames odd, the inverted copy on the next identifier.
  o.can.command_base_id = static_cast<std::uint32_t>(can.integer("command_base_id", "CAN id", 0x101, {0x101, 0x17F}));
  o.can.arm_base_id = static_cast<std::uint32_t>(can.integer("arm_base_id", "CAN id", 0x111, {0x101, 0x17F}));
  o.can.connection_id = static_cast<std::uint8_t>(can.integer("connection_id", "", 0x5A, {0, 0xFF}));
  o.can.resync_groups = can.int32("resync_groups", "groups", 2, {1, 10});
  if (o.can.enabled && (o.can.interface.empty() || o.can.interface.size() > 15)) {
    can.fail("interface", "a CAN interface name of 1 to 15 characters is needed");
  }
  if (o.can.command_base_id % 2 == 0) can.fail("command_base_id", "base identifiers must be odd (SRDO: normal odd, inverted even)");
  if (o.can.arm_base_id % 2 == 0) can.fail("arm_base_id", "base identifiers must be odd (SRDO: normal odd, inverted even)");
  const auto cmd_hi = o.can.command_base_id + 5, arm_hi = o.can.arm_base_id + 9;
  if (cmd_hi > 0x180 || arm_hi > 0x180) {
    can.fail("arm_base_id", "the command group (6 ids) and the arm group (10 ids) must end at or below 0x180");
  }
  if (o.can.command_base_id <= arm_hi && o.can.arm_base_id <= cmd_hi) {
    can.fail("command_base_id", "the command group (base..base+5) and the arm group (base..base+9) overlap");
  }
  can.finish();

  Section gpio = s.sub("gpio", false);
  auto line = [&](std::string_view key, std::int64_t def, std::int64_t min = 0) {
    return gpio.int32(key, "line", def, {min, 511});
  };
  o.gpio.enabled = gpio.boolean("enabled", false);
  o.gpio.chip = gpio.str("chip", "gpiochip0");
  o.gpio.permission_a_line = line("permission_a_line", 0);
  o.gpio.permission_b_line = line("permission_b_line", 1);
  o.gpio.full_speed_line = line("full_speed_line", 2);
  o.gpio.feedback_a_line = line("feedback_a_line", 3);
  o.gpio.feedback_b_line = line("feedback_b_line", 4);
  o.gpio.feedback_full_speed_line = line("feedback_full_speed_line", -1, -1);
  o.gpio.edm_line = line("edm_line", 5);
  o.gpio.reset_line = line("reset_line", 6);
  o.gpio.active_low = gpio.boolean("active_low", false);
  o.gpio.readback_settle = gpio.millis("readback_settle_ms", 20.0, {1.0, 1000.0});
  o.gpio.discrepancy_time = gpio.millis("discrepancy_ms", 20.0, {1.0, 1000.0});
  o.gpio.edm_time = gpio.millis("edm_time_ms", 300.0, {1.0, 5000.0});
  o.gpio.reset_min_press = gpio.millis("reset_min_press_ms", 120.0, {10.0, 10000.0});
  o.gpio.reset_max_press = gpio.millis("reset_max_press_ms", 4000.0, {10.0, 30000.0});
  if (o.gpio.enabled) {
    std::vector<int> lines{o.gpio.permission_a_line, o.gpio.permission_b_line, o.gpio.full_speed_line,
                           o.gpio.feedback_a_line,   o.gpio.feedback_b_line,   o.gpio.edm_line,
                           o.gpio.reset_line};
    if (o.gpio.feedback_full_speed_line >= 0) lines.push_back(o.gpio.feedback_full_speed_line);
    if (std::set<int>(lines.begin(), lines.end()).size() != lines.size()) {
      gpio.fail("permission_a_line", "every GPIO line must be distinct");
    }
    if (o.gpio.chip.empty()) gpio.fail("chip", "a GPIO chip is needed");
  }
  if (o.gpio.reset_min_press >= o.gpio.reset_max_press) {
    gpio.fail("reset_max_press_ms", "the valid reset press window is empty (min " + fmt_ms(o.gpio.reset_min_press) +
                                        ", max " + fmt_ms(o.gpio.reset_max_press) + ")");
  }
  gpio.finish();
  if (s.present() && !o.can.enabled && !o.gpio.enabled && !o.stdout_sink) {
    s.fail("stdout", "no output is enabled: nothing would carry the decision (enable can, gpio or stdout)");
  }
}

void read_diagnostics(Section& s, DiagnosticsConfig& d, const TimingConfig& t, const PerceptionConfig& p,
                      const CamerasConfig& cams) {
  d.camera_timeout = s.millis("camera_timeout_ms", 66.667, {1.0, 2000.0});
  d.frozen_frames = s.int32("frozen_frames", "frames", 2, {2, 100});
  d.brightness_min = s.num("brightness_min", "DN", 15.0, {0.0, 255.0});
  d.brightness_max = s.num("brightness_max", "DN", 240.0, {0.0, 255.0});
  d.contrast_min = s.num("contrast_min", "DN", 4.0, {0.0, 128.0});
  d.saturated_fraction_max = s.num("saturated_fraction_max", "fraction", 0.5, {0.0, 1.0});
  d.rebuild_max = s.millis("rebuild_max_ms", 3000.0, {0.0, 60000.0});
  d.arm_status_timeout = s.millis("arm_status_timeout_ms", 100.0, {1.0, 1000.0});
  d.arm_confirm_time = s.millis("arm_confirm_time_ms", 500.0, {1.0, 10000.0});
  if (d.brightness_min >= d.brightness_max) s.fail("brightness_max", "brightness_max must be above brightness_min");
  // A rebuild lasts phase 1 (phase1_frames at cameras.fps) and is reported up to the frame that ends it: a limit
  // not above that plus one frame would turn every light switch into a fault.
  if (cams.fps > 0.0) {
    const double phase1_ms = 1000.0 * (static_cast<double>(p.phase1_frames) + 1.0) / cams.fps;
    if (std::chrono::duration<double, std::milli>(d.rebuild_max).count() <= phase1_ms) {
      s.fail("rebuild_max_ms", "rebuild limit " + fmt_ms(d.rebuild_max) + " must exceed phase 1 plus one frame (" +
                                   canon_double(phase1_ms) + " ms: perception.phase1_frames at cameras.fps)");
    }
  }
  if (t.frame_period.count() > 0 && d.camera_timeout <= t.frame_period) {
    s.fail("camera_timeout_ms", "camera timeout " + fmt_ms(d.camera_timeout) + " must exceed the frame period " +
                                    fmt_ms(t.frame_period));
  }
  // A dead camera must be noticed within the response time the separation distance assumes (ISO 13855 T).
  if (t.frame_period.count() > 0 && d.camera_timeout > t.frame_period + t.processing_deadline) {
    s.fail("camera_timeout_ms", "camera timeout " + fmt_ms(d.camera_timeout) +
                                    " must not exceed frame period + processing deadline " +
                                    fmt_ms(t.frame_period + t.processing_deadline) +
                                    " (a dead camera would outlast the response time)");
  }
}

void read_daemon(Section& s, DaemonSection& d, const CamerasConfig& cams, const std::string& base_dir) {
  d.mlockall = s.boolean("mlockall", false);
  d.sched_fifo_priority = s.int32("sched_fifo_priority", "", 0, {0, 99});
  auto read_cpus = [&s](const char* key, std::vector<int>& out) {
    auto cpus = s.array(key, "cpu", std::vector<double>{}, {0.0, 1023.0}, 0, 64);
    for (double c : cpus) {
      if (c != std::floor(c)) {
        s.fail(key, "CPU numbers must be integers, got " + canon_double(c));
        break;
      }
      out.push_back(static_cast<int>(c));
    }
  };
  read_cpus("cpu_affinity", d.cpu_affinity);
  read_cpus("output_cpu_affinity", d.output_cpu_affinity);
  d.socket_path = resolve(base_dir, s.str("socket_path", "/run/safetyd/control.sock"));
  d.reset_group = s.str("reset_group", "safetyd-operators");
  // The marker belongs in the unit's RuntimeDirectory (tmpfs, like the socket): docs/safety.md "Crash-latched restart".
  d.run_marker = resolve(base_dir, s.str("run_marker", ""));
  if (d.run_marker.empty()) d.run_marker = d.socket_path + ".running";
  // Empty: no incident clips. The installed config (config/robot.toml) names the unit's StateDirectory.
  d.recorder_folder = resolve(base_dir, s.str("recorder_folder", ""));
  d.recorder_seconds = s.num("recorder_seconds", "s", 5.0, {0.0, 60.0});
  d.status_period = s.millis("status_period_ms", 1000.0, {100.0, 60000.0});
  d.output_folder = resolve(base_dir, s.str("output_folder", ""));
  d.run_seconds = s.num("run_seconds", "s", 0.0, {0.0, 86400.0});
  d.decision_log_folder = resolve(base_dir, s.str("decision_log_folder", ""));
  d.decision_log_file_mb = s.int32("decision_log_file_mb", "MiB", 64, {1, 4096});
  d.decision_log_files = s.int32("decision_log_files", "files", 8, {1, 10000});
  // sockaddr_un::sun_path holds 108 bytes including the terminator.
  if (d.socket_path.empty() || d.socket_path.size() > 107) {
    s.fail("socket_path", "the control socket path must have 1 to 107 characters");
  }
  if (d.reset_group.empty()) s.fail("reset_group", "a reset group is needed (who may release the interlock)");
  // The ring holds the history, one second after the trigger and one spare second (daemon/incident_writer.cpp).
  const double frames = (d.recorder_seconds + 2.0) * cams.fps * 2.0;
  const double bytes = frames * cams.width * cams.height * 3.0;
  if (bytes > 2.0e9) {
    s.fail("recorder_seconds", "the recorder ring would need " + canon_double(bytes / 1e9) + " GB (limit 2 GB)");
  }
}

}  // namespace

const char* to_string(CameraSourceKind k) {
  switch (k) {
    case CameraSourceKind::kV4l2: return "v4l2";
    case CameraSourceKind::kSim: return "sim";
    case CameraSourceKind::kReplay: return "replay";
    case CameraSourceKind::kCdnet: return "cdnet";
  }
  return "invalid";
}

const char* to_string(RestartMode m) { return m == RestartMode::kAutomatic ? "automatic" : "manual"; }

std::string ConfigErrors::to_string() const {
  std::string out;
  for (const auto& e : errors) out += e.to_string() + "\n";
  return out;
}

std::uint64_t fnv1a64(std::string_view bytes) {
  std::uint64_t h = 0xcbf29ce484222325ULL;
  for (char c : bytes) {
    h ^= static_cast<std::uint8_t>(c);
    h *= 0x100000001b3ULL;
  }
  return h;
}

namespace {

// Reads every section from `table`; returns the errors (empty when valid). `schema_out` receives the schema.
std::vector<ConfigError> read_all(const toml::table& table, const std::string& name, const std::string& base_dir,
                                  DaemonConfig& c, std::vector<SchemaEntry>* schema_out, Required* required_out) {
  auto ctx = std::make_shared<ReadContext>();
  ctx->file = name;
  Canon canon;
  Required scratch_required;
  Required& required = required_out != nullptr ? *required_out : scratch_required;
  required.insert("version");
  TableReader root_reader(table, ctx);
  require_version(root_reader, kDaemonConfigVersion);
  canon["version"] = std::to_string(kDaemonConfigVersion);
  Section root(root_reader, "", &canon, &required);

  auto section = [&](std::string_view key, bool is_required, auto&& fn) {
    Section s = root.sub(key, is_required);
    fn(s);
    s.finish();
  };
  section("cameras", true, [&](Section& s) { read_cameras(s, c.cameras, base_dir); });
  section("timing", true, [&](Section& s) { read_timing(s, c.timing, c.cameras); });
  section("perception", false, [&](Section& s) { read_perception(s, c.perception, c.cameras, base_dir); });
  section("robot", true, [&](Section& s) { read_robot(s, c.robot); });
  section("zones", true, [&](Section& s) { read_zones(s, c.zones, c.robot, c); });
  section("outputs", true, [&](Section& s) { read_outputs(s, c.outputs); });
  section("diagnostics", false, [&](Section& s) { read_diagnostics(s, c.diagnostics, c.timing, c.perception, c.cameras); });
  section("daemon", false, [&](Section& s) { read_daemon(s, c.daemon, c.cameras, base_dir); });
  // `root` wraps a copy of root_reader; the copy saw every section key, so it reports the unknown ones.
  root.finish();

  if (schema_out != nullptr) *schema_out = ctx->schema;
  for (const auto& [k, v] : canon) c.canonical += k + "=" + v + "\n";
  c.checksum = fnv1a64(c.canonical);
  c.source_file = name;
  return ctx->errors;
}

}  // namespace

namespace {

Expected<DaemonConfig, ConfigErrors> build(const toml::table& table, const std::string& name,
                                           const std::string& base_dir) {
  DaemonConfig c;
  std::vector<ConfigError> errors = read_all(table, name, base_dir, c, nullptr, nullptr);
  if (errors.empty()) return c;
  // File order: the first error is usually the cause of the rest. Errors without a line go last.
  std::stable_sort(errors.begin(), errors.end(), [](const ConfigError& a, const ConfigError& b) {
    const int la = a.line == 0 ? 1 << 30 : a.line;
    const int lb = b.line == 0 ? 1 << 30 : b.line;
    return la < lb;
  });
  return unexpected(ConfigErrors{std::move(errors)});
}

}  // namespace

Expected<DaemonConfig, ConfigErrors> parse_daemon_config(std::string_view text, const std::string& name,
                                                        const std::string& base_dir) {
  auto table = parse_toml_string(text, name);
  if (!table) return unexpected(ConfigErrors{{table.error()}});
  return build(*table, name, base_dir);
}

Expected<DaemonConfig, ConfigErrors> load_daemon_config(const std::string& path) {
  auto table = parse_toml_file(path);
  if (!table) return unexpected(ConfigErrors{{table.error()}});
  const std::string dir = std::filesystem::path(path).parent_path().string();
  return build(*table, path, dir.empty() ? "." : dir);
}

std::vector<SchemaEntry> daemon_config_schema() {
  DaemonConfig c;
  std::vector<SchemaEntry> schema;
  Required required;
  const toml::table empty;
  (void)read_all(empty, "<schema>", "", c, &schema, &required);
  // Array-of-table entries are declared with index 0; show them as "key[]".
  std::vector<SchemaEntry> out;
  out.push_back(SchemaEntry{"version", "integer", "", "(required)", std::to_string(kDaemonConfigVersion),
                            std::to_string(kDaemonConfigVersion)});
  for (auto e : schema) {
    std::string k;
    for (std::size_t i = 0; i < e.key.size(); ++i) {
      if (e.key[i] == '[') {
        const std::size_t close = e.key.find(']', i);
        k += "[]";
        i = close == std::string::npos ? e.key.size() : close;
      } else {
        k += e.key[i];
      }
    }
    const bool is_required = required.count(e.key) > 0;
    e.key = k;
    const bool is_table = e.type == "table" || e.type == "array of tables";
    if (is_required) {
      e.default_value = "(required)";
    } else if (e.default_value.empty() && !is_table) {
      e.default_value = "\"\"";
    } else if (is_table && e.type == "table") {
      e.default_value = "(optional)";
    }
    if (std::none_of(out.begin(), out.end(), [&](const SchemaEntry& o) { return o.key == e.key; })) {
      out.push_back(std::move(e));
    }
  }
  return out;
}

std::string format_schema(const std::vector<SchemaEntry>& schema) {
  std::size_t wk = 3, wt = 4, wu = 4, wd = 7, wmin = 3;
  for (const auto& e : schema) {
    wk = std::max(wk, e.key.size());
    wt = std::max(wt, e.type.size());
    wu = std::max(wu, e.unit.size());
    wd = std::max(wd, e.default_value.empty() ? std::size_t{10} : e.default_value.size());
    wmin = std::max(wmin, e.min.size());
  }
  auto pad = [](const std::string& s, std::size_t w) { return s + std::string(w > s.size() ? w - s.size() : 0, ' '); };
  std::string out = pad("key", wk) + "  " + pad("type", wt) + "  " + pad("unit", wu) + "  " + pad("default", wd) +
                    "  " + pad("min", wmin) + "  max\n";
  for (const auto& e : schema) {
    const std::string& def = e.default_value;
    out += pad(e.key, wk) + "  " + pad(e.type, wt) + "  " + pad(e.unit, wu) + "  " + pad(def, wd) + "  " +
           pad(e.min, wmin) + "  " + e.max + "\n";
  }
  return out;
}

safety::SeparationConfig to_separation_config(const DaemonConfig& c) {
  safety::SeparationConfig s;
  s.times.frame_period = c.timing.frame_period;
  s.times.processing_deadline = c.timing.processing_deadline;
  s.times.output_cycle = c.timing.output_cycle;
  s.times.arm_reaction = c.robot.arm_reaction;
  s.times.max_stereo_skew = c.cameras.max_stereo_skew;
  s.human_speed_m_s = c.robot.human_speed_mps;
  s.detection_capability_mm = c.perception.detection_capability_mm;
  s.person_uncertainty_m = c.perception.position_uncertainty_m;
  s.robot_uncertainty_m = c.robot.position_uncertainty_m;
  std::size_t count = 0;
  for (const auto& l : c.robot.speed_levels) {
    if (l.level < 0 || static_cast<std::size_t>(l.level) >= safety::kMaxSpeedLevels) continue;
    auto& d = s.levels[static_cast<std::size_t>(l.level)];
    d.robot_speed_m_s = l.max_tcp_speed_mps;
    d.stop_time_s = static_cast<double>(l.stop_time.count()) * 1e-9;
    d.stop_distance_m = l.stop_distance_m;
    count = std::max(count, static_cast<std::size_t>(l.level) + 1);
  }
  s.speed_level_count = static_cast<std::uint8_t>(count);
  return s;
}

safety::ZoneConfig to_zone_config(const DaemonConfig& c) {
  safety::ZoneConfig z;
  z.hysteresis_m = c.zones.hysteresis_m;
  for (const auto& f : c.zones.field_sets) {
    safety::FieldSet fs;
    fs.speed_level = static_cast<std::uint8_t>(f.speed_level);
    fs.protective_m = f.protective_m;
    fs.warning_m = f.warning_m;
    fs.slow_speed_percent = static_cast<std::uint8_t>(f.slow_speed_percent);
    fs.region.z_min = c.zones.height_min_m;
    fs.region.z_max = c.zones.height_max_m;
    (void)z.sets.push_back(fs);  // at most kMaxFieldSets entries were read
  }
  return z;
}

DerivedTiming derive_timing(const DaemonConfig& c) {
  DerivedTiming d;
  d.system_response = c.timing.frame_period + c.timing.processing_deadline + c.timing.output_cycle;
  d.decision_max_age = c.timing.frame_period + c.timing.processing_deadline;
  d.frames_per_deadline = c.timing.frame_period.count() > 0
                              ? static_cast<double>(c.timing.processing_deadline.count()) /
                                    static_cast<double>(c.timing.frame_period.count())
                              : 0.0;
  return d;
}

}  // namespace safetyd::config
