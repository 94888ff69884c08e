// safety-eval: measurements of safetyd's libraries against truth. Every subcommand prints a human summary, or
// one JSON object with --json. Single-threaded OpenCV, so that timings compare like with like.
#include <CLI/CLI.hpp>

#include <opencv2/core.hpp>

#include "subcommands.hpp"

int main(int argc, char** argv) {
  cv::setNumThreads(1);
  CLI::App app{"safety-eval: measure safetyd's perception, geometry and safety functions against truth"};
  app.require_subcommand(1);
  int exit_code = 0;
  safetyd::eval::register_detect(app, exit_code);
  safetyd::eval::register_distance(app, exit_code);
  safetyd::eval::register_safety(app, exit_code);
  safetyd::eval::register_reference(app, exit_code);
  safetyd::eval::register_replay(app, exit_code);
  safetyd::eval::register_soak(app, exit_code);
  CLI11_PARSE(app, argc, argv);
  return exit_code;
}
