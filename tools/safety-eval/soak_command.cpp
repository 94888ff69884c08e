// safety-eval soak --scenario S --log DIR: scores a soak run of the real daemon (tools/soak.sh) from its decision
// log against the simulator's truth.
//
//   replay              every decisions-*.sdl file in DIR is replayed (safety/decision_log.hpp): differences and
//                       gaps (records the writer dropped) must be 0.
//   frame of a step     the simulator source's sequence number is the frame whose content a camera shows
//                       (a frozen camera repeats it), so a step's frame is the larger of the two cameras'.
//   missed_stops        as `safety-eval safety` defines them: per person entry into the protective field P of the
//                       active set, the first frame with true distance < P - S_s (the set's stopping distance)
//                       must have output STOP or FAULT.
//   faults              every fault newly latched (StepOutcome::latched_faults). Explained when it is raised
//                       between an injected camera fault's start and its end plus `--fault-grace-s` and is either
//                       that fault's own diagnostic (cover -> kCoveredLens, freeze -> kFrozenImage) or, while that
//                       diagnostic is latched, one of its consequences: a camera that delivers no new frame (a
//                       frozen one repeats its sequence number) means no new pair, hence kCameraTimeout,
//                       kDeadlineMissed (no pair processed in time) and kStaleEvidence; a covered camera gives no
//                       evidence, hence kStaleEvidence and kDeadlineMissed. Anything else is unexplained.
//   injected_detected   injected faults whose own diagnostic is latched at some step in that window (it may have
//                       been latched already by an earlier fault that no reset has cleared yet).
// Exit code 0 when differences, gaps, missed stops and unexplained faults are all 0 and every injected fault was
// detected; 1 otherwise; 2 when the inputs cannot be read.
#include <algorithm>
#include <cinttypes>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "config/scenario_loader.hpp"
#include "json_writer.hpp"
#include "safety/decision_log.hpp"
#include "sim/simulator.hpp"
#include "subcommands.hpp"

namespace safetyd::eval {
namespace {

// The cause each injected camera fault must latch: a stopped (or hung) camera delivers nothing, so its own cause is
// the camera timeout.
safety::Cause own_cause(sim::CameraFault k) {
  switch (k) {
    case sim::CameraFault::kCover: return safety::Cause::kCoveredLens;
    case sim::CameraFault::kFreeze: return safety::Cause::kFrozenImage;
    case sim::CameraFault::kStop: return safety::Cause::kCameraTimeout;
    case sim::CameraFault::kHang: return safety::Cause::kCameraTimeout;
  }
  return safety::Cause::kCameraTimeout;
}

struct SoakOptions {
  std::string scenario;
  std::string log_dir;
  double fault_grace_s = 2.0;
  bool json = false;
  bool trace = false;
};

int fail(const std::string& msg) {
  std::cerr << "safety-eval soak: " << msg << "\n";
  return 2;
}

std::uint32_t mask_bit(safety::Cause c) {
  return 1U << (static_cast<unsigned>(c) - safety::FaultMask::kFirst);
}

struct FaultSeen {
  double t_s = 0.0;
  safety::Cause cause = safety::Cause::kNone;
  bool explained = false;
};

int run_soak(const SoakOptions& o) {
  auto spec = config::load_scenario(o.scenario);
  if (!spec) return fail(spec.error().to_string());
  auto simr = sim::Simulator::create(*spec);
  if (!simr) return fail("simulator: " + simr.error().message);
  const sim::Simulator& sim = *simr;

  std::vector<std::filesystem::path> files;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(o.log_dir, ec)) {
    const std::string n = e.path().filename().string();
    if (n.rfind("decisions-", 0) == 0 && e.path().extension() == ".sdl") files.push_back(e.path());
  }
  if (ec) return fail(o.log_dir + ": " + ec.message());
  if (files.empty()) return fail(o.log_dir + ": no decisions-*.sdl file");
  std::sort(files.begin(), files.end());

  std::size_t records = 0, steps = 0, gaps = 0, differences = 0;
  std::uint64_t entries = 0, missed = 0, resets_accepted = 0, resets_refused = 0;
  std::map<safety::SafetyState, std::uint64_t> by_state;
  std::vector<FaultSeen> faults;
  std::vector<bool> injected_hit(spec->camera_faults.size(), false);
  struct Memo {
    bool inside = false, entry_open = false, seen = false;
  };
  std::map<int, Memo> memo;
  std::int64_t last_frame = -1;
  std::uint32_t prev_latched = 0;
  sim::FrameTruth truth;
  for (const auto& path : files) {
    std::ifstream f(path, std::ios::binary);
    const std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    auto log = safety::decode_log(bytes);
    if (!log) return fail(path.string() + ": byte " + std::to_string(log.error().offset) + ": " + log.error().message);
    auto mon = safety::Monitor::create(log->header.monitor);
    if (!mon) return fail(path.string() + ": recorded monitor configuration refused: " + mon.error().message);
    const safety::ReplayReport rep = safety::replay_log(*mon, *log);
    records += rep.records;
    steps += rep.steps;
    gaps += rep.gaps;
    differences += rep.differences.size();
    for (const auto& d : rep.differences) {
      if (differences - rep.differences.size() < 20)
        std::fprintf(stderr, "difference step %" PRIu64 ": %s recorded %s replayed %s\n", d.step, d.diff.field.c_str(),
                     d.diff.recorded.c_str(), d.diff.replayed.c_str());
    }
    const auto& mcfg = log->header.monitor;
    for (const auto& r : log->records) {
      if (r.kind == safety::StepKind::kGap) continue;
      const auto& d = r.out.decision;
      ++by_state[d.state];
      if (r.out.reset.handled) ++(r.out.reset.accepted ? resets_accepted : resets_refused);
      const auto frame = static_cast<std::int64_t>(std::max(r.in.cameras[0].sequence, r.in.cameras[1].sequence));
      const double t_s = static_cast<double>(frame) / sim.fps();
      // Newly latched faults.
      const std::uint32_t fresh = r.out.latched_faults & ~prev_latched;
      prev_latched = r.out.latched_faults;
      for (unsigned b = 0; b < 32; ++b) {
        if ((fresh & (1U << b)) == 0) continue;
        FaultSeen fs{t_s, static_cast<safety::Cause>(safety::FaultMask::kFirst + b), false};
        for (const auto& cf : spec->camera_faults) {
          if (t_s < cf.start_s || t_s > cf.end_s + o.fault_grace_s) continue;
          const bool cover = cf.kind == sim::CameraFault::kCover;
          const safety::Cause own = own_cause(cf.kind);
          const bool own_latched = (r.out.latched_faults & mask_bit(own)) != 0;
          const bool consequence = fs.cause == safety::Cause::kStaleEvidence ||
                                   fs.cause == safety::Cause::kDeadlineMissed ||
                                   (!cover && fs.cause == safety::Cause::kCameraTimeout);
          if (fs.cause == own || (own_latched && consequence)) fs.explained = true;
        }
        faults.push_back(fs);
      }
      for (std::size_t k = 0; k < spec->camera_faults.size(); ++k) {
        const auto& cf = spec->camera_faults[k];
        const safety::Cause own = own_cause(cf.kind);
        if (t_s >= cf.start_s && t_s <= cf.end_s + o.fault_grace_s && (r.out.latched_faults & mask_bit(own)) != 0)
          injected_hit[k] = true;
      }
      if (r.kind != safety::StepKind::kFrame || frame == last_frame || !r.in.cameras[0].present) continue;
      last_frame = frame;
      sim.truth(frame, truth);
      if (o.trace) {
        std::fprintf(stderr, "t %.3f %s 0x%04x latched 0x%05x truth", t_s, safety::to_string(d.state),
                     static_cast<unsigned>(d.cause), r.out.latched_faults);
        for (const auto& p : truth.people) std::fprintf(stderr, " %d:%.2f", p.id, p.min_distance_m);
        std::fprintf(stderr, " seen");
        for (const auto& p : r.in.persons)
          std::fprintf(stderr, " %d:%.2f/%u", p.track_id, p.distance_lo_m, static_cast<unsigned>(p.cameras));
        std::fprintf(stderr, " valid %d", r.in.evidence_valid ? 1 : 0);
        // Each camera's sequence number, capture time (ms) and image signature: what the frozen and timeout checks judge.
        for (const auto& c : r.in.cameras)
          std::fprintf(stderr, " cam %" PRIu64 "@%.1f/%016" PRIx64, c.sequence, c.captured_at.seconds() * 1e3,
                       c.health.signature);
        std::fprintf(stderr, "\n");
      }
      const std::size_t set = std::min<std::size_t>(d.field_set, mcfg.zones.sets.size() - 1);
      const double P = mcfg.zones.sets[set].protective_m;
      const double S_s = mcfg.separation.levels[mcfg.zones.sets[set].speed_level].stop_distance_m;
      const bool stop_now = d.state == safety::SafetyState::kStop || d.state == safety::SafetyState::kFault;
      for (const auto& p : truth.people) {
        Memo& m = memo[p.id];
        const bool inside = p.min_distance_m < P;
        if (inside && (!m.inside || !m.seen)) {
          ++entries;
          m.entry_open = true;
        }
        if (m.entry_open && p.min_distance_m < P - S_s) {
          if (!stop_now) {
            ++missed;
            std::fprintf(stderr, "missed stop: person %d at frame %" PRId64 " (%.2f s), true distance %.3f m, output %s\n",
                         p.id, frame, t_s, p.min_distance_m, safety::to_string(d.state));
          }
          m.entry_open = false;
        }
        if (!inside) m.entry_open = false;
        m.inside = inside;
        m.seen = true;
      }
    }
  }
  const auto unexplained = static_cast<std::size_t>(std::count_if(faults.begin(), faults.end(),
                                                                 [](const FaultSeen& f) { return !f.explained; }));
  const auto detected = static_cast<std::size_t>(std::count(injected_hit.begin(), injected_hit.end(), true));
  const double sim_s = static_cast<double>(last_frame + 1) / sim.fps();
  if (o.json) {
    JsonWriter j;
    j.field("scenario", o.scenario).field("files", files.size()).field("records", records).field("steps", steps);
    j.field("simulated_s", sim_s).field("replay_differences", differences).field("gaps", gaps);
    j.field("protective_entries", entries).field("missed_stops", missed);
    j.field("faults", faults.size()).field("unexplained_faults", unexplained);
    j.field("injected_faults", spec->camera_faults.size()).field("injected_detected", detected);
    j.field("resets_accepted", resets_accepted).field("resets_refused", resets_refused);
    j.field("steps_run", by_state[safety::SafetyState::kRun]).field("steps_slow", by_state[safety::SafetyState::kSlow]);
    j.field("steps_stop", by_state[safety::SafetyState::kStop]).field("steps_fault", by_state[safety::SafetyState::kFault]);
    j.begin_array("unexplained");
    for (const auto& fs : faults)
      if (!fs.explained) {
        char c[8];
        std::snprintf(c, sizeof c, "0x%04x", static_cast<unsigned>(fs.cause));
        j.begin_object().field("t_s", fs.t_s).field("cause", std::string(c)).field("message",
                                                                                 safety::cause_message(fs.cause)).end();
      }
    j.end();
    std::cout << j.str() << "\n";
  } else {
    std::printf("soak %s: %zu files, %zu records, %.1f s simulated\n", o.scenario.c_str(), files.size(), records, sim_s);
    std::printf("  replay differences %zu, gaps %zu\n", differences, gaps);
    std::printf("  protective entries %" PRIu64 ", missed stops %" PRIu64 "\n", entries, missed);
    std::printf("  faults %zu (unexplained %zu), injected %zu, detected %zu, resets accepted %" PRIu64
                " refused %" PRIu64 "\n",
                faults.size(), unexplained, spec->camera_faults.size(), detected, resets_accepted, resets_refused);
    std::size_t shown = 0;
    for (const auto& fs : faults)
      if (!fs.explained && shown++ < 20)
        std::printf("  unexplained fault at %.2f s: 0x%04x %s\n", fs.t_s, static_cast<unsigned>(fs.cause),
                    safety::cause_message(fs.cause));
    std::printf("  steps RUN %" PRIu64 " SLOW %" PRIu64 " STOP %" PRIu64 " FAULT %" PRIu64 "\n",
                by_state[safety::SafetyState::kRun], by_state[safety::SafetyState::kSlow],
                by_state[safety::SafetyState::kStop], by_state[safety::SafetyState::kFault]);
  }
  const bool ok = differences == 0 && gaps == 0 && missed == 0 && unexplained == 0 &&
                  detected == spec->camera_faults.size();
  return ok ? 0 : 1;
}

}  // namespace

void register_soak(CLI::App& app, int& exit_code) {
  auto opts = std::make_shared<SoakOptions>();
  CLI::App* cmd = app.add_subcommand("soak", "score a soak run's decision log against the simulator's truth");
  cmd->add_option("--scenario", opts->scenario, "the scenario the daemon ran")->required()->check(CLI::ExistingFile);
  cmd->add_option("--log", opts->log_dir, "the daemon's decision_log_folder")->required();
  cmd->add_option("--fault-grace-s", opts->fault_grace_s, "a fault may latch this long after the injected one ends");
  cmd->add_flag("--json", opts->json, "print one JSON object");
  cmd->add_flag("--trace", opts->trace, "per-frame decision, truth and the chain's persons on stderr");
  cmd->callback([opts, &exit_code] { exit_code = run_soak(*opts); });
}

}  // namespace safetyd::eval
