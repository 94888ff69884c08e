#include "daemon/safety_wiring.hpp"

#include "config/reference_file.hpp"

#include <array>
#include <cmath>
#include <string_view>

#include "daemon/pipeline_factory.hpp"

namespace safetyd::daemon {

safety::MonitorConfig to_monitor_config(const config::DaemonConfig& c, std::uint32_t calibration_checksum) {
  safety::MonitorConfig m;
  m.zones = config::to_zone_config(c);
  m.separation = config::to_separation_config(c);

  auto& d = m.diagnostics;
  d.frame_timeout = c.diagnostics.camera_timeout;
  // The evidence may be as old as the decision the output cycle still accepts: one frame period plus the
  // processing deadline (the same bound the output stage applies, config::derive_timing).
  d.max_evidence_age = config::derive_timing(c).decision_max_age;
  d.rebuild_limit = c.diagnostics.rebuild_max;
  d.image.min_mean_luma = c.diagnostics.brightness_min;
  d.image.max_mean_luma = c.diagnostics.brightness_max;
  d.image.min_contrast = c.diagnostics.contrast_min;
  d.image.max_bright_fraction = c.diagnostics.saturated_fraction_max;
  // frozen_frames counts identical frames in a row; the monitor counts repeats after the first.
  d.frozen_identical_frames = static_cast<std::uint32_t>(std::max(1, c.diagnostics.frozen_frames - 1));
  d.expected_config_checksum = checksum32(c.checksum);
  d.expected_calibration_checksum = calibration_checksum;
  d.arm_status_timeout = c.diagnostics.arm_status_timeout;
  d.arm_stop_confirm_time = c.diagnostics.arm_confirm_time;
  d.arm_slow_confirm_time = c.diagnostics.arm_confirm_time;

  m.restart.automatic_restart = c.zones.restart == config::RestartMode::kAutomatic;
  m.restart.automatic_restart_clear_time = c.zones.auto_restart_clear_time;
  m.restart.minimum_stop_time = c.zones.min_stop_time;
  m.restart.reset_press_min = c.outputs.gpio.reset_min_press;
  m.restart.reset_press_max = c.outputs.gpio.reset_max_press;
  m.rebuild_reaction = safety::SafetyState::kSlow;
  return m;
}

safety::ChainConfig to_chain_config(const config::DaemonConfig& c) {
  safety::ChainConfig k;
  auto& bg = k.perception.background;
  bg.k_sigma = c.perception.k_sigma;
  bg.sigma_floor = c.perception.sigma_floor_dn;
  bg.global_change_fraction = c.perception.global_change_fraction;
  bg.build_duration_s = static_cast<double>(c.perception.phase1_frames) / c.cameras.fps;
  bg.nominal_frame_interval_s = 1.0 / c.cameras.fps;  // a slow host learns per frame no faster than at fps
  k.perception.blobs.min_area_px = c.perception.min_blob_px;
  k.perception.blobs.max_area_px = c.perception.max_blob_px;
  k.perception.tracker.occlusion_timeout_s = static_cast<double>(c.perception.occlusion_time.count()) * 1e-9;

  auto& r = k.robot;
  r.base.shape = safety::BaseShape::kBox;
  r.base.length_m = c.robot.base_length_m;
  r.base.width_m = c.robot.base_width_m;
  r.base.height_m = c.robot.base_height_m;
  r.arm.T_robot_armbase = Eigen::Isometry3d(
      Eigen::Translation3d(c.robot.arm_mount_m[0], c.robot.arm_mount_m[1], c.robot.arm_mount_m[2]));
  r.arm.radius_m = c.robot.link_radius_m;
  r.arm.tool_length_m = c.robot.tool_length_m;
  // Z_r is a term of the minimum separation (safety/separation.hpp): not added to the parts a second time.
  r.margin_m = 0.0;

  k.workspace.z_min_m = c.zones.height_min_m;
  k.workspace.z_max_m = c.zones.height_max_m;
  k.max_person_speed_mps = c.robot.human_speed_mps;
  return k;
}


std::uint32_t rig_checksum(const vision::StereoRig& rig) noexcept {
  // One definition, shared with the commissioning reference's header (config/reference_file.hpp).
  return config::rig_checksum(rig);
}

std::string compare_robot(const config::RobotConfig& a, const SimRobotFacts& b) {
  std::string out;
  auto check = [&](const char* key, double configured, double rendered) {
    if (std::abs(configured - rendered) > 1e-3) {
      out += std::string(out.empty() ? "" : ", ") + "robot." + key + " = " + std::to_string(configured) +
             " but the scenario renders " + std::to_string(rendered);
    }
  };
  check("base_length_m", a.base_length_m, b.base_length_m);
  check("base_width_m", a.base_width_m, b.base_width_m);
  check("base_height_m", a.base_height_m, b.base_height_m);
  check("arm_mount_m[0]", a.arm_mount_m[0], b.mount_x_m);
  check("arm_mount_m[1]", a.arm_mount_m[1], b.mount_y_m);
  check("arm_mount_m[2]", a.arm_mount_m[2], b.mount_z_m);
  for (std::size_t i = 0; i < 5; ++i) {
    const std::string key = "link_radius_m[" + std::to_string(i) + "]";
    check(key.c_str(), a.link_radius_m[i], b.radius_m[i]);
  }
  check("tool_length_m", a.tool_length_m, b.tool_length_m);
  return out;
}

}  // namespace safetyd::daemon
