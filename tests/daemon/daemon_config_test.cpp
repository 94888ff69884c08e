// The daemon's config schema: a table of malformed files, each with the message it must produce
// (file:line:column: key: text), the bundled examples, and the checksum's canonical form.
#include "config/daemon_config.hpp"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

namespace safetyd::config {
namespace {

// A minimal valid file. Line numbers are referred to by the table below: keep the layout.
constexpr const char* kBase =
    "version = 1\n"                       // 1
    "[cameras]\n"                         // 2
    "source = \"replay\"\n"               // 3
    "fps = 30.0\n"                        // 4
    "[[cameras.camera]]\n"                // 5
    "name = \"a\"\n"                      // 6
    "folder = \"a\"\n"                    // 7
    "calibration = \"a.yaml\"\n"          // 8
    "[[cameras.camera]]\n"                // 9
    "name = \"b\"\n"                      // 10
    "folder = \"b\"\n"                    // 11
    "calibration = \"b.yaml\"\n"          // 12
    "[timing]\n"                          // 13
    "frame_period_ms = 33.333\n"          // 14
    "processing_deadline_ms = 50.0\n"     // 15
    "output_cycle_ms = 20.0\n"            // 16
    "sct_ms = 50.0\n"                     // 17
    "[robot]\n"                           // 18
    "[[robot.speed_level]]\n"             // 19
    "level = 0\n"                         // 20
    "max_tcp_speed_mps = 0.25\n"          // 21
    "stop_time_ms = 200.0\n"              // 22
    "stop_distance_m = 0.05\n"            // 23
    "[zones]\n"                           // 24
    "[[zones.field_set]]\n"               // 25
    "name = \"slow\"\n"                   // 26
    "speed_level = 0\n"                   // 27
    "protective_m = 1.7\n"                // 28
    "warning_m = 2.5\n"                   // 29
    "[outputs]\n"                         // 30
    "stdout = true\n";                    // 31

std::string replace_line(int line, const std::string& text) {
  std::istringstream in(kBase);
  std::string out, l;
  for (int i = 1; std::getline(in, l); ++i) out += (i == line ? text : l) + "\n";
  return out;
}

std::string first_lines(int n) {
  std::istringstream in(kBase);
  std::string out, l;
  for (int i = 1; i <= n && std::getline(in, l); ++i) out += l + "\n";
  return out;
}

Expected<DaemonConfig, ConfigErrors> parse(const std::string& text) {
  return parse_daemon_config(text, "test.toml", "/cfg");
}

TEST(DaemonConfig, BaseIsValid) {
  auto c = parse(kBase);
  ASSERT_TRUE(c) << c.error().to_string();
  EXPECT_EQ(c->cameras.source, CameraSourceKind::kReplay);
  EXPECT_EQ(c->cameras.camera[1].folder, "/cfg/b");  // relative paths resolve against the file's folder
  EXPECT_EQ(c->timing.frame_period, std::chrono::microseconds(33'333));
  ASSERT_EQ(c->zones.field_sets.size(), 1u);
  EXPECT_DOUBLE_EQ(c->zones.field_sets[0].warning_m, 2.5);
  EXPECT_EQ(c->zones.restart, RestartMode::kManual);  // default
  EXPECT_EQ(c->diagnostics.frozen_frames, 2);          // optional section absent: defaults
}

struct Case {
  const char* name;
  std::string text;
  const char* where;    // expected "file:line:" prefix of the first error
  const char* key;      // expected key
  const char* message;  // expected part of the message
};

class Malformed : public ::testing::TestWithParam<Case> {};

TEST_P(Malformed, FirstErrorNamesFileLineAndKey) {
  const Case& c = GetParam();
  auto r = parse(c.text);
  ASSERT_FALSE(r) << "accepted: " << c.name;
  const ConfigError& e = r.error().errors.front();
  const std::string s = e.to_string();
  EXPECT_EQ(s.rfind(c.where, 0), 0u) << s;
  EXPECT_EQ(e.key, c.key) << s;
  EXPECT_NE(s.find(c.message), std::string::npos) << s;
}

std::string append(const std::string& extra) { return std::string(kBase) + extra; }

INSTANTIATE_TEST_SUITE_P(
    Table, Malformed,
    ::testing::Values(
        Case{"syntax", replace_line(4, "fps = = 30"), "test.toml:4:", "", ""},
        Case{"missing_version", replace_line(1, "# no version"), "test.toml:", "version", "missing required"},
        Case{"unsupported_version", replace_line(1, "version = 2"), "test.toml:1:", "version", "not supported"},
        Case{"unknown_key", replace_line(4, "fsp = 30.0"), "test.toml:4:", "cameras.fsp", "unknown key"},
        Case{"unknown_section", append("[camera]\nfps = 1\n"), "test.toml:32:", "camera", "unknown key"},
        Case{"wrong_type", replace_line(4, "fps = \"thirty\""), "test.toml:4:", "cameras.fps", "expected a number"},
        Case{"out_of_range", replace_line(4, "fps = 500.0"), "test.toml:4:", "cameras.fps", "outside [1, 120]"},
        Case{"bad_enum", replace_line(3, "source = \"usb\""), "test.toml:3:", "cameras.source", "not one of"},
        Case{"missing_required_key", replace_line(15, "# none"), "test.toml:13:", "timing.processing_deadline_ms",
             "required key is missing"},
        Case{"entry_key_out_of_range", replace_line(28, "protective_m = 0.01"), "test.toml:28:",
             "zones.field_set[0].protective_m", "outside"},
        Case{"warning_inside_protective", replace_line(29, "warning_m = 1.72"), "test.toml:29:",
             "zones.field_set[0].warning_m", "must lie outside the protective field"},
        Case{"output_cycle_not_below_sct", replace_line(17, "sct_ms = 20.0"), "test.toml:16:",
             "timing.output_cycle_ms", "must be below the SCT"},
        Case{"deadline_too_long", replace_line(15, "processing_deadline_ms = 70.0"), "test.toml:15:",
             "timing.processing_deadline_ms", "frame period x deadline_frames"},
        Case{"period_does_not_match_fps", replace_line(14, "frame_period_ms = 40.0"), "test.toml:14:",
             "timing.frame_period_ms", "does not match cameras.fps"},
        Case{"baseline_zero", replace_line(4, "baseline_m = 0.0"), "test.toml:4:", "cameras.baseline_m",
             "must be > 0.05 m"},
        Case{"one_camera", replace_line(9, "[cameras.extra]"), "test.toml:5:", "cameras.camera", "exactly two"},
        Case{"replay_without_folder", replace_line(11, "# none"), "test.toml:9:", "cameras.camera[1].folder",
             "needs a frame folder"},
        Case{"field_set_level_unknown", replace_line(27, "speed_level = 3"), "test.toml:27:",
             "zones.field_set[0].speed_level", "has no [[robot.speed_level]]"},
        Case{"no_output", replace_line(31, "stdout = false"), "test.toml:31:", "outputs.stdout", "no output"},
        Case{"can_groups_overlap", append("[outputs.can]\nenabled = true\ncommand_base_id = 0x10F\n"),
             "test.toml:34:", "outputs.can.command_base_id", "overlap"},
        Case{"can_id_range", append("[outputs.can]\ncommand_base_id = 0x800\n"), "test.toml:33:",
             "outputs.can.command_base_id", "outside [257, 383]"},
        Case{"can_id_even", append("[outputs.can]\narm_base_id = 0x120\n"), "test.toml:33:",
             "outputs.can.arm_base_id", "must be odd"},
        Case{"gpio_lines_clash", append("[outputs.gpio]\nenabled = true\npermission_b_line = 0\n"),
             "test.toml:32:", "outputs.gpio.permission_a_line", "must be distinct"},
        Case{"cpu_not_integer", append("[daemon]\ncpu_affinity = [1.5]\n"), "test.toml:33:", "daemon.cpu_affinity",
             "must be integers"},
        Case{"output_cpu_not_integer", append("[daemon]\noutput_cpu_affinity = [0, 0.5]\n"), "test.toml:33:",
             "daemon.output_cpu_affinity", "must be integers"},
        Case{"render_priority_range", replace_line(4, "sim_render_fifo_priority = -1"), "test.toml:4:",
             "cameras.sim_render_fifo_priority", "outside [0, 99]"},
        Case{"time_scale_range", replace_line(4, "sim_time_scale = 0.5"), "test.toml:4:",
             "cameras.sim_time_scale", "outside [1, 20]"},
        // A replayed (or live) camera has no scene schedule the daemon could run faster.
        Case{"time_scale_needs_paced_sim", replace_line(4, "sim_time_scale = 2.0"), "test.toml:4:",
             "cameras.sim_time_scale", "needs source \"sim\" with realtime = true"},
        Case{"priority_range", append("[daemon]\nsched_fifo_priority = 120\n"), "test.toml:33:",
             "daemon.sched_fifo_priority", "outside [0, 99]"},
        Case{"automatic_restart_too_quick",
             replace_line(24, "[zones]\nrestart = \"automatic\"\nauto_restart_clear_ms = 100.0"), "test.toml:26:",
             "zones.auto_restart_clear_ms", "at least min_stop_time_ms"},
        // T_r = 33.333 + 50 + 20 + 20 (arm reaction) + 10 (skew) ms; ISO/TS 15066 for v_h 1.6 m/s, v_r 0.25 m/s,
        // T_s 0.2 s, S_s 0.05 m, C 0.85 m (d > 40 mm), Z_d 0.15, Z_r 0.02: 0.5333 + 0.0333 + 0.05 + 0.85 + 0.17.
        Case{"protective_below_separation", replace_line(28, "protective_m = 1.6"), "test.toml:28:",
             "zones.field_set[0].protective_m", "smaller than the minimum separation: required 1.637 m"},
        Case{"speed_level_gap", replace_line(20, "level = 1"), "test.toml:19:", "robot.speed_level",
             "without gaps"},
        Case{"stop_distance_inconsistent", replace_line(23, "stop_distance_m = 0.2"), "test.toml:19:",
             "robot.speed_level", "exceeds speed x stop time"},
        // Phase 1 (60 frames at 30 fps) plus the frame that ends it: 2033 ms.
        Case{"rebuild_limit_within_phase1", append("[diagnostics]\nrebuild_max_ms = 2000.0\n"), "test.toml:33:",
             "diagnostics.rebuild_max_ms", "must exceed phase 1 plus one frame"},
        Case{"misspelt_section", replace_line(18, "[robots]"), "test.toml:18:", "robots", "unknown key"},
        Case{"missing_section", first_lines(29), "test.toml:", "outputs", "required table is missing"}),
    [](const ::testing::TestParamInfo<Case>& i) { return std::string(i.param.name); });

// Automatic restart with live cameras needs the commissioning reference: without it a person standing still from
// power-on is learnt as background (the HIL's scenario_present_at_start_noref row: RUN with the person there).
TEST(DaemonConfig, AutomaticRestartWithLiveCamerasNeedsAReference) {
  auto edit = [](std::string t, const std::string& from, const std::string& to) {
    const auto at = t.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    return at == std::string::npos ? t : t.replace(at, from.size(), to);
  };
  std::string live = edit(kBase, "source = \"replay\"", "source = \"v4l2\"");
  live = edit(live, "folder = \"a\"", "device = \"/dev/video0\"");
  live = edit(live, "folder = \"b\"", "device = \"/dev/video1\"");
  ASSERT_TRUE(parse(live)) << "manual restart (the default) needs no reference";
  const std::string automatic = edit(live, "[zones]\n", "[zones]\nrestart = \"automatic\"\n");
  const auto r = parse(automatic);
  ASSERT_FALSE(r);
  ASSERT_EQ(r.error().errors.size(), 1u) << r.error().to_string();
  EXPECT_EQ(r.error().errors[0].key, "zones.restart");
  EXPECT_EQ(r.error().errors[0].line, 25);
  EXPECT_NE(r.error().errors[0].message.find("commissioning reference"), std::string::npos);
  const auto with_ref = parse(edit(automatic, "[timing]\n", "[perception]\nreference_file = \"ref.bin\"\n[timing]\n"));
  EXPECT_TRUE(with_ref) << with_ref.error().to_string();
  // A replayed or simulated source is a test input, not a workspace.
  EXPECT_TRUE(parse(edit(kBase, "[zones]\n", "[zones]\nrestart = \"automatic\"\n")));
}

TEST(DaemonConfig, EveryErrorIsReported) {
  std::string text = replace_line(4, "fps = 500.0");
  text = text.replace(text.find("sct_ms = 50.0"), 13, "sct_ms = 1e9");
  auto r = parse(text);
  ASSERT_FALSE(r);
  EXPECT_GE(r.error().errors.size(), 2u);
  EXPECT_EQ(r.error().errors[0].line, 4);  // file order
}

TEST(DaemonConfig, ChecksumIgnoresLayoutButNotValues) {
  auto a = parse(kBase);
  ASSERT_TRUE(a);
  // Comments, blank lines, 30 vs 30.0 and key order within a table are not part of the canonical form.
  std::string reordered = replace_line(4, "# a comment\nfps = 30");
  auto b = parse(reordered);
  ASSERT_TRUE(b) << b.error().to_string();
  EXPECT_EQ(a->checksum, b->checksum);
  auto c = parse(replace_line(29, "warning_m = 1.9"));
  ASSERT_TRUE(c);
  EXPECT_NE(a->checksum, c->checksum);
  // The checksum is FNV-1a-64 of the canonical text, which lists every key once with its value.
  EXPECT_EQ(a->checksum, fnv1a64(a->canonical));
  EXPECT_NE(a->canonical.find("zones.field_set[0].warning_m=2.5\n"), std::string::npos);
  EXPECT_NE(a->canonical.find("diagnostics.frozen_frames=2\n"), std::string::npos);  // defaults included
}

TEST(DaemonConfig, Fnv1a64ReferenceVectors) {
  // Published FNV-1a 64-bit test vectors (Fowler/Noll/Vo).
  EXPECT_EQ(fnv1a64(""), 0xcbf29ce484222325ULL);
  EXPECT_EQ(fnv1a64("a"), 0xaf63dc4c8601ec8cULL);
  EXPECT_EQ(fnv1a64("foobar"), 0x85944171f73967e8ULL);
}

TEST(DaemonConfig, SchemaListsEveryKeyWithUnitAndRange) {
  const auto schema = daemon_config_schema();
  auto find = [&](const std::string& k) -> const SchemaEntry* {
    for (const auto& e : schema) {
      if (e.key == k) return &e;
    }
    return nullptr;
  };
  ASSERT_NE(find("version"), nullptr);
  const SchemaEntry* sct = find("timing.sct_ms");
  ASSERT_NE(sct, nullptr);
  EXPECT_EQ(sct->unit, "ms");
  EXPECT_EQ(sct->default_value, "50");
  const SchemaEntry* prot = find("zones.field_set[].protective_m");
  ASSERT_NE(prot, nullptr);
  EXPECT_EQ(prot->default_value, "(required)");
  EXPECT_NE(find("daemon.socket_path"), nullptr);
  EXPECT_NE(find("outputs.gpio.reset_max_press_ms"), nullptr);
  EXPECT_NE(find("robot.speed_level[].stop_time_ms"), nullptr);
  const std::string table = format_schema(schema);
  EXPECT_NE(table.find("cameras.max_stereo_skew_ms"), std::string::npos);
  // Every key the loader reads is in the schema: a valid file's canonical keys all appear there.
  auto base = parse(kBase);
  ASSERT_TRUE(base);
  std::istringstream lines(base->canonical);
  for (std::string l; std::getline(lines, l);) {
    std::string key = l.substr(0, l.find('='));
    for (std::size_t p; (p = key.find("[0]")) != std::string::npos || (p = key.find("[1]")) != std::string::npos;) {
      key.replace(p, 3, "[]");
    }
    EXPECT_NE(find(key), nullptr) << key;
  }
}

TEST(DaemonConfig, BundledExamplesAreValid) {
  for (const char* f : {"config/robot.toml", "config/demo.toml"}) {
    auto c = load_daemon_config(std::string(SAFETYD_SOURCE_DIR) + "/" + f);
    EXPECT_TRUE(c) << f << ": " << (c ? "" : c.error().to_string());
  }
  auto robot = load_daemon_config(std::string(SAFETYD_SOURCE_DIR) + "/config/robot.toml");
  ASSERT_TRUE(robot);
  EXPECT_EQ(robot->cameras.source, CameraSourceKind::kV4l2);
  EXPECT_TRUE(robot->outputs.can.enabled);
  EXPECT_EQ(robot->outputs.can.interface, "can0");
  EXPECT_TRUE(robot->outputs.gpio.enabled);
  EXPECT_EQ(robot->zones.restart, RestartMode::kManual);
}

TEST(DaemonConfig, UnreadableFile) {
  auto c = load_daemon_config("/nonexistent/safetyd.toml");
  ASSERT_FALSE(c);
  EXPECT_EQ(c.error().errors[0].code, ConfigErrc::kFileUnreadable);
  EXPECT_NE(c.error().to_string().find("/nonexistent/safetyd.toml"), std::string::npos);
}

TEST(DaemonConfig, DerivedTiming) {
  auto c = parse(kBase);
  ASSERT_TRUE(c);
  const DerivedTiming t = derive_timing(*c);
  // 33.333 + 50 + 20 ms, and the stale limit is frame period + processing deadline.
  EXPECT_EQ(t.system_response, std::chrono::microseconds(103'333));
  EXPECT_EQ(t.decision_max_age, std::chrono::microseconds(83'333));
}

}  // namespace
}  // namespace safetyd::config
