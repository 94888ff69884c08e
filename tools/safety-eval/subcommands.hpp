// safety-eval subcommands. Each lives in its own file and registers itself on the app; main.cpp calls every
// register_* function. A subcommand's callback stores its process exit code in `exit_code`.
#pragma once

#include <CLI/CLI.hpp>

#include "vision/perception.hpp"

namespace safetyd::eval {

// Experiments: `--second-mode-step N` and `--second-mode-recent N` on detect, distance and safety. -1 (option
// not given) keeps the product's BackgroundParams value; step 0 turns the second mode off.
struct SecondModeOption {
  int step = -1;
  int recent = -1;
  double separation = -1.0;
  int return_check = -1;  // BackgroundParams::return_check_frames
};
inline void add_second_mode_option(CLI::App* cmd, SecondModeOption& o) {
  cmd->add_option("--second-mode-step", o.step,
                  "experiment: background second-mode evidence step (0 = off; default: the product's)")
      ->check(CLI::Range(0, 64));
  cmd->add_option("--second-mode-recent", o.recent,
                  "experiment: row updates a sight of mode 1 keeps the second mode usable (default: the product's)")
      ->check(CLI::Range(1, 255));
  cmd->add_option("--second-mode-separation", o.separation,
                  "experiment: mode 2 counts beyond this many k (sigma1 + sigma2) from mode 1 (default: the product's)")
      ->check(CLI::Range(0.0, 4.0));
  cmd->add_option("--return-check-frames", o.return_check,
                  "experiment: frames of one sweep of the kept model's test (0 = off; default: the product's)")
      ->check(CLI::Range(0, 3600));
}
inline void apply_second_mode(vision::PerceptionParams& params, const SecondModeOption& o) {
  if (o.step >= 0) params.background.second_mode_step = o.step;
  if (o.recent >= 1) params.background.second_mode_recent = o.recent;
  if (o.separation >= 0.0) params.background.second_mode_separation = o.separation;
  if (o.return_check >= 0) params.background.return_check_frames = o.return_check;
}

// detect: perception measured against truth (simulator scenarios, CDnet folders, Wallflower) and OpenCV MOG2.
void register_detect(CLI::App& app, int& exit_code);
// distance: the person chain's person-robot distance against the simulator's truth (issue 4).
void register_distance(CLI::App& app, int& exit_code);
// safety: simulator -> person chain -> safety monitor on a fake clock (issue 5).
void register_safety(CLI::App& app, int& exit_code);
// reference: records the commissioning reference file from the simulator.
void register_reference(CLI::App& app, int& exit_code);
// replay: re-run the monitor over a daemon decision log and report every difference (issue 9).
void register_replay(CLI::App& app, int& exit_code);
// soak: hours of chained simulated scenarios with seeded camera faults and operator resets (issue 9).
void register_soak(CLI::App& app, int& exit_code);

}  // namespace safetyd::eval
