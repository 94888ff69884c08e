// The commissioning reference recorded from the simulator, as an installer records it on site: the scenario's
// room with its people and camera faults removed (the workspace declared empty), the arm doing what it does, over
// `frames` frames; the arm's pixels (the chain's model mask at each frame's joint angles, not the truth labels)
// are unknown. Shared by `safety-eval detect`, `safety`, `reference` so that all measure the same product path.
#pragma once

#include <ctime>
#include <optional>
#include <string>

#include "config/reference_file.hpp"
#include "core/expected.hpp"
#include "safety/person_chain.hpp"
#include "safety/robot_model.hpp"
#include "safety/robot_model_mask.hpp"
#include "sim/scenario.hpp"
#include "sim/simulator.hpp"

namespace safetyd::eval {

inline Expected<config::CommissioningReference, std::string> record_sim_reference(const sim::ScenarioSpec& spec,
                                                                                 const safety::ChainConfig& cfg,
                                                                                 int frames) {
  sim::ScenarioSpec empty = spec;
  empty.people.clear();
  empty.camera_faults.clear();
  auto simr = sim::Simulator::create(empty);
  if (!simr) return unexpected("reference: " + simr.error().message);
  const vision::StereoRig& rig = simr->rig();
  auto robot = safety::RobotModel::create(cfg.robot);
  if (!robot) return unexpected(std::string("reference: robot model: ") + safety::to_string(robot.error()));
  std::array<std::optional<safety::RobotMaskRenderer>, 2> renderers;
  std::array<cv::Mat1b, 2> masks;
  for (std::size_t c = 0; c < 2; ++c) {
    auto r = safety::RobotMaskRenderer::create(rig.cameras[c]);
    if (!r) return unexpected(std::string("reference: robot mask renderer"));
    renderers[c].emplace(std::move(*r));
    masks[c] = cv::Mat1b(rig.cameras[c].model.height(), rig.cameras[c].model.width(), static_cast<std::uint8_t>(0));
  }
  std::array<sim::RenderedCamera, 2> out;
  sim::FrameTruth truth;
  simr->allocate(out, truth);
  config::ReferenceRecorder rec(rig.cameras[0].model.width(), rig.cameras[0].model.height());
  for (int f = 0; f < frames; ++f) {
    simr->render(f, out, truth);
    auto pose = robot->pose(truth.joint_rad);
    if (!pose) return unexpected(std::string("reference: joint angles rejected"));
    for (std::size_t c = 0; c < 2; ++c) {
      auto st = renderers[c]->render(*pose, cfg.robot_mask, masks[c]);
      if (!st) return unexpected(std::string("reference: robot mask"));
      if (!rec.add(c, out[c].image, masks[c])) return unexpected(std::string("reference: bad frame"));
    }
  }
  auto ref = rec.finish(config::rig_checksum(rig), static_cast<std::int64_t>(std::time(nullptr)), {"cam0", "cam1"});
  if (!ref) return unexpected(ref.error().message);
  return std::move(*ref);
}

// Gives both cameras of `chain` the reference.
inline Expected<void, std::string> apply_reference(safety::PersonChain& chain, const config::CommissioningReference& r) {
  for (std::size_t c = 0; c < 2; ++c) {
    auto s = chain.set_reference(c, r.cameras[c].mean, r.cameras[c].sigma, r.cameras[c].known);
    if (!s) return unexpected(std::string("reference for camera ") + std::to_string(c) + ": " + safety::to_string(s.error()));
  }
  return {};
}

}  // namespace safetyd::eval
