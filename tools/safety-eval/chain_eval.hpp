// Shared by `safety-eval distance` and `safety-eval safety`: the PersonChain configured for a simulator scenario
// (the robot geometry the scenario renders) and the association of the chain's persons with the true people.
#pragma once

#include <cmath>
#include <limits>
#include <memory>
#include <string>

#include "config/scenario_loader.hpp"
#include "core/expected.hpp"
#include "safety/person_chain.hpp"
#include "sim/scenario.hpp"
#include "sim/simulator.hpp"
#include "subcommands.hpp"

namespace safetyd::eval {

// The chain's configuration for a scenario: defaults everywhere, the robot as the simulator builds it (base solid,
// arm mount and link radii, tool). Nothing is taken from the truth that the daemon would not have from its config.
inline safety::ChainConfig chain_config_for(const sim::ScenarioSpec& spec) {
  safety::ChainConfig cfg;
  auto& base = cfg.robot.base;
  base.shape = spec.base.shape == sim::BaseShape::kBox ? safety::BaseShape::kBox : safety::BaseShape::kCylinder;
  base.length_m = spec.base.length_m;
  base.width_m = spec.base.width_m;
  base.radius_m = spec.base.radius_m;
  base.height_m = spec.base.height_m;
  cfg.robot.arm.T_robot_armbase = Eigen::Isometry3d(Eigen::Translation3d(spec.arm.mount_m));
  cfg.robot.arm.radius_m = spec.arm.radius_m;
  cfg.robot.arm.tool_length_m = spec.arm.tool_length_m;
  cfg.perception.background.nominal_frame_interval_s = 1.0 / spec.fps;  // as the daemon sets it from cameras.fps
  return cfg;
}

// A scenario file loaded, its simulator and the chain built for it: how both commands start.
struct ScenarioChain {
  sim::ScenarioSpec spec;
  std::unique_ptr<sim::Simulator> sim;
  std::unique_ptr<safety::PersonChain> chain;
};

// `carve`: ChainConfig::carve_single_camera (off in the product; `safety-eval distance --carve` evaluates it).
// `nominal_prior`: ChainConfig::nominal_prior (off in the product; `safety-eval distance --nominal-prior`).
// `second_mode` overrides BackgroundParams::second_mode_* where set (`--second-mode-step/-recent`, experiments).
inline Expected<ScenarioChain, std::string> open_scenario_chain(const std::string& path, bool carve = false,
                                                                bool nominal_prior = false,
                                                                SecondModeOption second_mode = {},
                                                                bool top_point_axis = false) {
  auto spec = config::load_scenario(path);
  if (!spec) return unexpected(spec.error().to_string());
  auto simr = sim::Simulator::create(*spec);
  if (!simr) return unexpected(path + ": " + simr.error().message);
  ScenarioChain sc;
  sc.sim = std::make_unique<sim::Simulator>(std::move(*simr));
  safety::ChainConfig cc = chain_config_for(*spec);
  cc.carve_single_camera = carve;
  cc.nominal_prior = nominal_prior;
  cc.nominal_from_bearings = !top_point_axis;
  apply_second_mode(cc.perception, second_mode);
  auto chainr = safety::PersonChain::create(sc.sim->rig(), cc);
  if (!chainr) return unexpected(std::string("chain: ") + safety::to_string(chainr.error()));
  sc.chain = std::make_unique<safety::PersonChain>(std::move(*chainr));
  sc.spec = std::move(*spec);
  return sc;
}

// The true person a chain estimate belongs to: person_index (1-based, 0 none) at the estimate's representative
// pixel in the first camera that saw it, or at the nearest person pixel within `search_px`.
inline int true_person_of(const safety::PersonEstimate& est, const std::array<sim::RenderedCamera, 2>& cams,
                          int search_px = 4) {
  for (std::size_t c = 0; c < 2; ++c) {
    if (est.track[c] < 0) continue;
    const cv::Mat1b& idx = cams[c].person_index;
    const int u = static_cast<int>(std::lround(est.px[c].x()));
    const int v = static_cast<int>(std::lround(est.px[c].y()));
    int best = 0;
    int best_d2 = std::numeric_limits<int>::max();
    for (int dy = -search_px; dy <= search_px; ++dy)
      for (int dx = -search_px; dx <= search_px; ++dx) {
        const int x = u + dx, y = v + dy;
        if (x < 0 || y < 0 || x >= idx.cols || y >= idx.rows) continue;
        const int k = idx(y, x);
        if (k == 0) continue;
        const int d2 = dx * dx + dy * dy;
        if (d2 < best_d2) {
          best_d2 = d2;
          best = k;
        }
      }
    if (best > 0) return best;
  }
  return 0;
}

}  // namespace safetyd::eval
