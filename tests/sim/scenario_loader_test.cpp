// Scenario TOML: values land in the spec; malformed files give errors with file, line and key.
// At -O2, g++ 12 flags Expected::error()'s std::get_if dereference (inlined into gtest's EXPECT_EQ) as a
// potential null dereference although error() checks the alternative first: a false positive.
#pragma GCC diagnostic ignored "-Wnull-dereference"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <utility>

#include "config/scenario_loader.hpp"

namespace safetyd::config {
namespace {

constexpr const char* kGood = R"(version = 1
name = "t"
duration_s = 25
seed = 11

[rig]
baseline_m = 0.5
height_m = 0.6

[base]
shape = "cylinder"
radius_m = 0.3

[room.switch]
off_s = [5.0, 6.0]

[[arm.waypoint]]
t_s = 0
q_deg = [0, 10, 0, 20, 0, 30, 0]
[[arm.waypoint]]
t_s = 4
q_deg = [90, 10, 0, 20, 0, 30, 0]

[[person]]
id = 3
start_s = 1.5
pattern = "checks"
  [[person.waypoint]]
  x_m = 2.0
  y_m = 1.0
  [[person.waypoint]]
  x_m = 1.0
  y_m = 1.0
  speed_mps = 2.0
  wait_s = 4

[[camera_fault]]
camera = 1
kind = "freeze"
start_s = 2
end_s = 3
)";

TEST(ScenarioLoader, ReadsEachCameraFaultKind) {
  const std::pair<const char*, sim::CameraFault> kinds[] = {
      {"cover", sim::CameraFault::kCover}, {"freeze", sim::CameraFault::kFreeze}, {"stop", sim::CameraFault::kStop}};
  for (const auto& [name, kind] : kinds) {
    const std::string text = std::string("version = 1\n[[camera_fault]]\ncamera = 0\nkind = \"") + name +
                             "\"\nstart_s = 1\nend_s = 2\n";
    auto s = load_scenario_string(text, "kinds.toml");
    ASSERT_TRUE(s) << name << ": " << s.error().to_string();
    ASSERT_EQ(s->camera_faults.size(), 1u);
    EXPECT_EQ(s->camera_faults[0].kind, kind) << name;
  }
}

TEST(ScenarioLoader, ReadsEveryTable) {
  auto s = load_scenario_string(kGood, "good.toml");
  ASSERT_TRUE(s) << s.error().to_string();
  EXPECT_EQ(s->name, "t");
  EXPECT_DOUBLE_EQ(s->duration_s, 25.0);
  EXPECT_EQ(s->seed, 11u);
  EXPECT_DOUBLE_EQ(s->rig.baseline_m, 0.5);
  EXPECT_DOUBLE_EQ(s->rig.height_m, 0.6);
  EXPECT_EQ(s->base.shape, sim::BaseShape::kCylinder);
  EXPECT_DOUBLE_EQ(s->base.radius_m, 0.3);
  ASSERT_EQ(s->arm.trajectory.size(), 2u);
  EXPECT_NEAR(s->arm.trajectory[1].q_rad[0], M_PI / 2, 1e-12);  // degrees in the file, radians in the spec
  ASSERT_FALSE(s->room.lights.empty());  // the default lights, each switched off by the room switch
  for (const auto& l : s->room.lights) {
    ASSERT_EQ(l.off_intervals_s.size(), 1u);
    EXPECT_DOUBLE_EQ(l.off_intervals_s[0][0], 5.0);
  }
  ASSERT_EQ(s->people.size(), 1u);
  EXPECT_EQ(s->people[0].id, 3);
  EXPECT_EQ(s->people[0].pattern, sim::ClothingPattern::kChecks);
  ASSERT_EQ(s->people[0].path.size(), 2u);
  EXPECT_DOUBLE_EQ(s->people[0].path[1].speed_mps, 2.0);
  EXPECT_DOUBLE_EQ(s->people[0].path[1].wait_s, 4.0);
  ASSERT_EQ(s->camera_faults.size(), 1u);
  EXPECT_EQ(s->camera_faults[0].kind, sim::CameraFault::kFreeze);
}

struct Bad {
  const char* text;
  ConfigErrc code;
  int line;
  const char* key;
};

TEST(ScenarioLoader, MalformedFilesNameFileLineAndKey) {
  const Bad cases[] = {
      {"version = 1\nduration_s = 20\nfpss = 30\n", ConfigErrc::kUnknownKey, 3, "fpss"},
      {"version = 1\n[rig]\nbaseline_m = \"wide\"\n", ConfigErrc::kWrongType, 3, "rig.baseline_m"},
      {"version = 1\n[[person]]\nid = 1\n[[person.waypoint]]\nx_m = 2\ny_m = 0\n[[person.waypoint]]\nx_m = 1\n"
       "y_m = 0\nspeed_mps = 2.5\n",
       ConfigErrc::kOutOfRange, 10, "person[0].waypoint[1].speed_mps"},
      {"duration_s = 20\n", ConfigErrc::kMissingVersion, 0, "version"},
      {"version = 2\n", ConfigErrc::kUnsupportedVersion, 1, "version"},
      {"version = 1\n[room]\n[[room.light]]\nx_m = 0\ny_m = 0\noff_s = [3.0]\n", ConfigErrc::kBadValue, 6,
       "room.light[0].off_s"},
      {"version = 1\n[[camera_fault]]\ncamera = 2\nkind = \"cover\"\nstart_s = 1\nend_s = 2\n",
       ConfigErrc::kOutOfRange, 3, "camera_fault[0].camera"},
      {"version = 1\n[[person]]\nid = 1\n[[person.waypoint]]\nx_m = 0.1\ny_m = 0.0\n", ConfigErrc::kCrossField, 5,
       "person[0].waypoint[0].x_m"},
      {"version = 1\nduration_s = = 3\n", ConfigErrc::kSyntax, 2, ""},
  };
  for (const Bad& b : cases) {
    auto s = load_scenario_string(b.text, "bad.toml");
    ASSERT_FALSE(s) << b.text;
    const ConfigError& e = s.error();
    EXPECT_EQ(e.code, b.code) << e.to_string();
    EXPECT_EQ(e.file, "bad.toml");
    if (b.line > 0) {
      EXPECT_EQ(e.line, b.line) << e.to_string();
      EXPECT_NE(e.to_string().find("bad.toml:" + std::to_string(b.line) + ":"), std::string::npos) << e.to_string();
    }
    if (*b.key) {
      EXPECT_EQ(e.key, b.key) << e.to_string();
    }
  }
}

TEST(ScenarioLoader, MissingFileIsAnError) {
  auto s = load_scenario("/nonexistent/scenario.toml");
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, ConfigErrc::kFileUnreadable);
}

}  // namespace
}  // namespace safetyd::config
