// safety-eval reference: records the commissioning reference (config/reference_file.hpp) from the simulator: the
// scenario's room with people and camera faults removed (the workspace declared empty), `--frames` frames, the
// arm's pixels (the chain's robot model mask) unknown. With --config, the scenario and robot come from a daemon
// config whose cameras.source is "sim", so the file matches what that daemon loads.
#include <iostream>
#include <memory>
#include <string>

#include "chain_eval.hpp"
#include "config/daemon_config.hpp"
#include "config/reference_file.hpp"
#include "config/scenario_loader.hpp"
#include "sim_reference.hpp"
#include "subcommands.hpp"

namespace safetyd::eval {

namespace {

struct ReferenceOptions {
  std::string scenario, config, out;
  int frames = 60;
};

int fail(const std::string& msg) {
  std::cerr << "safety-eval reference: " << msg << "\n";
  return 2;
}

int run_reference(const ReferenceOptions& o) {
  std::string scenario = o.scenario;
  if (!o.config.empty()) {
    auto cfg = config::load_daemon_config(o.config);
    if (!cfg) return fail(o.config + ": invalid config");
    if (cfg->cameras.source != config::CameraSourceKind::kSim)
      return fail(o.config + ": cameras.source is not \"sim\"; recording from live cameras is not implemented yet");
    scenario = cfg->cameras.scenario;
  }
  if (scenario.empty()) return fail("give --scenario or --config");
  auto spec = config::load_scenario(scenario);
  if (!spec) return fail(spec.error().to_string());
  auto ref = record_sim_reference(*spec, chain_config_for(*spec), o.frames);
  if (!ref) return fail(ref.error());
  if (auto s = config::save_reference(o.out, *ref); !s) return fail(s.error().message);
  std::printf("reference %s: %dx%d, %u frames, calibration checksum 0x%08x\n", o.out.c_str(), ref->width,
              ref->height, ref->frames, ref->calibration_checksum);
  return 0;
}

}  // namespace

void register_reference(CLI::App& app, int& exit_code) {
  auto opts = std::make_shared<ReferenceOptions>();
  CLI::App* cmd = app.add_subcommand("reference", "record the commissioning reference (empty workspace) from the simulator");
  auto* sc = cmd->add_option("--scenario", opts->scenario, "simulator scenario TOML")->check(CLI::ExistingFile);
  auto* cf = cmd->add_option("--config", opts->config, "daemon config (cameras.source = \"sim\")")->check(CLI::ExistingFile);
  sc->excludes(cf);
  cmd->add_option("--frames", opts->frames, "frames of the empty workspace")->check(CLI::Range(2, 3000));
  cmd->add_option("--out", opts->out, "reference file to write")->required();
  cmd->callback([opts, &exit_code] { exit_code = run_reference(*opts); });
}

}  // namespace safetyd::eval
