// safety-eval replay RECORDING: re-runs safety::Monitor::step over a decision log (daemon.decision_log_folder,
// safety/decision_log.hpp) with the monitor configuration its header carries, and reports every difference
// between the recorded and the replayed step (step, field, recorded vs replayed).
// Exit codes: 0 every step reproduced bit for bit, 1 differences, 2 the recording cannot be read (truncated,
// corrupt, wrong version) or its monitor configuration is refused.
#include <cstdio>
#include <fstream>
#include <iostream>
#include <iterator>
#include <memory>
#include <string>
#include <vector>

#include "json_writer.hpp"
#include "safety/decision_log.hpp"
#include "subcommands.hpp"

namespace safetyd::eval {
namespace {

struct ReplayOptions {
  std::string recording;
  bool json = false;
};

int run_replay(const ReplayOptions& o) {
  std::ifstream f(o.recording, std::ios::binary);
  if (!f) {
    std::cerr << "safety-eval replay: " << o.recording << ": cannot open\n";
    return 2;
  }
  const std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  auto log = safety::decode_log(bytes);
  if (!log) {
    std::cerr << "safety-eval replay: " << o.recording << ": byte " << log.error().offset << ": "
              << log.error().message << "\n";
    return 2;
  }
  auto monitor = safety::Monitor::create(log->header.monitor);
  if (!monitor) {
    std::cerr << "safety-eval replay: " << o.recording << ": the recorded monitor configuration is refused: "
              << monitor.error().message << "\n";
    return 2;
  }
  const safety::ReplayReport rep = safety::replay_log(*monitor, *log);
  if (o.json) {
    JsonWriter j;
    j.field("recording", o.recording).field("records", rep.records).field("steps", rep.steps);
    j.field("gaps", rep.gaps).field("rejected", rep.rejected).field("dropped", rep.dropped);
    char cs[40];  // hex strings: a 64-bit value does not survive JSON readers that use doubles
    std::snprintf(cs, sizeof cs, "0x%016llx", static_cast<unsigned long long>(log->header.config_checksum));
    j.field("config_checksum", std::string(cs));
    std::snprintf(cs, sizeof cs, "0x%08x", static_cast<unsigned>(log->header.calibration_checksum));
    j.field("calibration_checksum", std::string(cs));
    j.field("differences_count", rep.differences.size());
    j.begin_array("differences");
    for (const auto& d : rep.differences) {
      j.begin_object().field("step", d.step).field("record", d.record).field("field", d.diff.field);
      j.field("recorded", d.diff.recorded).field("replayed", d.diff.replayed).end();
    }
    j.end();
    std::cout << j.str() << "\n";
  } else {
    std::printf("%s: %zu records, %zu steps replayed, %zu gaps (%llu records dropped by the writer), %zu records "
                "with a state this monitor cannot have produced\n",
                o.recording.c_str(), rep.records, rep.steps, rep.gaps, static_cast<unsigned long long>(rep.dropped),
                rep.rejected);
    for (const auto& d : rep.differences) {
      std::printf("  step %llu (record %zu): %s recorded %s replayed %s\n", static_cast<unsigned long long>(d.step),
                  d.record, d.diff.field.c_str(), d.diff.recorded.c_str(), d.diff.replayed.c_str());
    }
    std::printf("%zu differences\n", rep.differences.size());
  }
  return rep.differences.empty() ? 0 : 1;
}

}  // namespace

void register_replay(CLI::App& app, int& exit_code) {
  auto opts = std::make_shared<ReplayOptions>();
  CLI::App* cmd = app.add_subcommand("replay", "re-run the safety monitor over a decision log and compare");
  cmd->add_option("recording", opts->recording, "decision log file (decisions-NNNNNN.sdl)")->required();
  cmd->add_flag("--json", opts->json, "print one JSON object");
  cmd->callback([opts, &exit_code] { exit_code = run_replay(*opts); });
}

}  // namespace safetyd::eval
