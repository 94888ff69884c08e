// The daemon's mapping from its config file to the monitor and the chain: the bundled configs must build a
// monitor (its own validation checks the field sizes against ISO 13855 / ISO/TS 15066), every mapped value
// arrives where it belongs, and the calibration checksum notices any change of a number.
#include <gtest/gtest.h>

#include <cmath>

#include "config/daemon_config.hpp"
#include "daemon/pipeline_factory.hpp"
#include "daemon/safety_wiring.hpp"

namespace safetyd::daemon {
namespace {

config::DaemonConfig load(const char* name) {
  auto c = config::load_daemon_config(std::string(SAFETYD_SOURCE_DIR) + "/" + name);
  EXPECT_TRUE(c) << (c ? "" : c.error().to_string());
  return c ? *c : config::DaemonConfig{};
}

TEST(SafetyWiring, BundledConfigsBuildAMonitor) {
  for (const char* name : {"config/demo.toml", "config/robot.toml", "tests/hil/guest/etc/safetyd-hil.toml"}) {
    const auto c = load(name);
    const auto m = to_monitor_config(c, 0x1234U);
    auto monitor = safety::Monitor::create(m);
    ASSERT_TRUE(monitor) << name << ": " << monitor.error().message;
    ASSERT_EQ(m.zones.sets.size(), c.zones.field_sets.size()) << name;
    for (std::size_t i = 0; i < m.zones.sets.size(); ++i) {
      EXPECT_EQ(m.zones.sets[i].protective_m, c.zones.field_sets[i].protective_m);
      EXPECT_EQ(m.zones.sets[i].warning_m, c.zones.field_sets[i].warning_m);
    }
    EXPECT_EQ(m.diagnostics.frame_timeout, c.diagnostics.camera_timeout);
    EXPECT_EQ(m.diagnostics.expected_calibration_checksum, 0x1234U);
    EXPECT_EQ(m.diagnostics.expected_config_checksum, checksum32(c.checksum));
    EXPECT_EQ(m.diagnostics.frozen_identical_frames + 1, static_cast<std::uint32_t>(c.diagnostics.frozen_frames));
    EXPECT_EQ(m.diagnostics.arm_status_timeout, c.diagnostics.arm_status_timeout);
    EXPECT_EQ(m.restart.minimum_stop_time, c.zones.min_stop_time);
    EXPECT_EQ(m.restart.automatic_restart, c.zones.restart == config::RestartMode::kAutomatic);
  }
}

TEST(SafetyWiring, ChainConfigCarriesTheRobotAndPerceptionKeys) {
  const auto c = load("config/robot.toml");
  const auto k = to_chain_config(c);
  EXPECT_TRUE(k.valid());
  EXPECT_EQ(k.perception.background.k_sigma, c.perception.k_sigma);
  EXPECT_EQ(k.perception.blobs.min_area_px, c.perception.min_blob_px);
  EXPECT_DOUBLE_EQ(k.perception.background.build_duration_s, c.perception.phase1_frames / c.cameras.fps);
  EXPECT_DOUBLE_EQ(k.perception.background.nominal_frame_interval_s, 1.0 / c.cameras.fps);
  EXPECT_EQ(k.robot.base.length_m, c.robot.base_length_m);
  EXPECT_EQ(k.robot.arm.T_robot_armbase.translation().z(), c.robot.arm_mount_m[2]);
  EXPECT_EQ(k.robot.arm.radius_m, c.robot.link_radius_m);
  EXPECT_EQ(k.workspace.z_max_m, c.zones.height_max_m);
}

vision::StereoRig rig() {
  vision::StereoRig r;
  for (int i = 0; i < 2; ++i) {
    vision::Kb4Params<double> p;
    p.fx = p.fy = 160.0;
    p.cx = 319.5;
    p.cy = 239.5;
    p.k = {0.03, -0.006, 0.0008, -0.00005};
    p.max_incidence = 92.5 * M_PI / 180.0;
    p.width = 640;
    p.height = 480;
    r.cameras[static_cast<std::size_t>(i)].model = vision::Kb4CameraD(p);
    r.cameras[static_cast<std::size_t>(i)].T_robot_camera =
        Eigen::Isometry3d(Eigen::Translation3d(0.25, i == 0 ? 0.2 : -0.2, 0.5));
  }
  return r;
}

TEST(SafetyWiring, RigChecksumSeesEveryNumber) {
  const auto a = rig();
  EXPECT_EQ(rig_checksum(a), rig_checksum(rig()));
  auto b = rig();
  auto p = b.cameras[1].model.params();
  p.k[3] += 1e-12;
  b.cameras[1].model = vision::Kb4CameraD(p);
  EXPECT_NE(rig_checksum(a), rig_checksum(b));
  auto c = rig();
  c.cameras[0].T_robot_camera.translation().x() += 1e-9;
  EXPECT_NE(rig_checksum(a), rig_checksum(c));
}

TEST(SafetyWiring, CompareRobotNamesWhatDiffers) {
  config::RobotConfig r;
  SimRobotFacts same{r.base_length_m, r.base_width_m, r.base_height_m, r.arm_mount_m[0], r.arm_mount_m[1],
                     r.arm_mount_m[2], r.link_radius_m, r.tool_length_m};
  EXPECT_EQ(compare_robot(r, same), "");
  SimRobotFacts other = same;
  other.radius_m[2] += 0.01;
  other.base_height_m += 0.05;
  const std::string d = compare_robot(r, other);
  EXPECT_NE(d.find("link_radius_m[2]"), std::string::npos) << d;
  EXPECT_NE(d.find("base_height_m"), std::string::npos) << d;
}

}  // namespace
}  // namespace safetyd::daemon
