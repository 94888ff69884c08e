// safety-eval safety: simulator -> PersonChain -> safety::Monitor on a fake clock (the frame times), scored against
// the simulator's exact person-robot distances (issue 5, section 5).
//
// Setup. Monitor: default_monitor_config() (docs/safety.md worked example) with automatic restart allowed (nobody
// presses reset in a simulation). Arm status, one per frame, received at the frame time: the simulator's joint
// angles, speed level 1 (full speed: the simulated arm moves all the time and does not slow down, so the larger
// field set is the right one), and the arm acknowledges the previous decision at once (STOP/FAULT -> kStopped and
// stop_acknowledged, SLOW -> kSlowed and slow_acknowledged, RUN -> kRunning). The simulated arm does not actually
// stop, so the true distances are those of a moving arm (conservative for the margins). Cameras: sequence number =
// the frame whose content the camera shows + 1 (a frozen camera repeats it), captured at the frame time; chain
// processing counts as within its deadline; checksums match. The decision for frame f is made at f's time.
//
// Commissioning reference (the daemon's perception.reference_file): by default recorded from the scenario with its
// people and camera faults removed (--reference-frames, default 60 = 2 s; sim_reference.hpp), or loaded from a file
// through the daemon's loader (--reference FILE); --no-reference starts the models from the first frame instead.
//
// Definitions (truth = the simulator's exact minimum distance per person; P = protective_m of the field set the
// decision reports as active; S_s = the stop distance of that set's speed level, SeparationConfig::levels):
//   protective_entries  per person: the frames at which its true distance falls below P (from >= P, or on its first
//                       frame in the room already below P).
//   missed_stops        entries for which, at the first frame of the entry with true distance < P - S_s (the arm's
//                       stopping travel no longer fits between the person and the field edge), the output is not
//                       STOP or FAULT. Entries that never get that deep are not counted as missed.
//   stop episode        a maximal run of frames whose output is STOP for a field cause (kProtectiveField,
//                       kRestartInterlock, kMinimumStopTime); it starts when the output enters such a STOP from
//                       RUN/SLOW or from the start-up STOP (the first field STOP after start counts as well).
//   stop_margin_m_min   over the stop episodes that start with cause kProtectiveField: min over people of the true
//                       distance at the first frame, minus P. Negative: STOP came after the entry.
//   false_stops         stop episodes during which nobody is, at any frame, truly within P + 0.5 m; not counted:
//                       the power-on episode when it never had cause kProtectiveField (nothing was detected: the
//                       arm had not started yet and waits for the restart interlock's clear time, as a start after
//                       power-on must), reported as false_stops_startup_interlock. A power-on episode that false
//                       detections prolonged (cause kProtectiveField with nobody near) is a false stop.
//   false_stops_startup_interlock  0 or 1: the power-on episode above.
//   false_stops_with_startup        false_stops + false_stops_startup_interlock (the definition before session 6).
//   faults              each transition into FAULT, with its cause and time; plus the set of causes seen.
//   decisions_per_s     Monitor::step calls per second of the thread's time spent inside step() (throughput).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <iostream>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "chain_eval.hpp"
#include "sim_reference.hpp"
#include "config/scenario_loader.hpp"
#include "json_writer.hpp"
#include "safety/diagnostics.hpp"
#include "safety/monitor.hpp"
#include "sim/simulator.hpp"
#include "subcommands.hpp"

namespace safetyd::eval {

namespace {

struct SafetyOptions {
  std::string scenario;
  bool json = false;
  std::int64_t max_frames = -1;
  bool trace = false;
  std::string dump_dir;  // diagnostics: chain masks, tracks and persons every dump_every frames
  int dump_every = 30;
  std::int64_t dump_from = 0;  // first frame dumped (a long scenario's moment, without dumping all before it)
  bool no_reference = false;  // start without the commissioning reference (to compare)
  int reference_frames = 60;  // frames of the empty room recorded into the reference
  std::string reference_file; // load this reference instead of recording one (the daemon's path)
  SecondModeOption second_mode;  // experiment: BackgroundParams::second_mode_*; -1 = the product default
};

using Clock = std::chrono::steady_clock;

int fail(const std::string& msg) {
  std::cerr << "safety-eval safety: " << msg << "\n";
  return 2;
}

std::string hex(safety::Cause c) {
  char b[16];
  std::snprintf(b, sizeof b, "0x%04x", static_cast<unsigned>(c));
  return b;
}

// Diagnostics: per camera the frame with the chain's robot mask (blue), final foreground (person red, robot
// yellow), track boxes (green detected, cyan held, red merged/coasting) and every person's representative pixel;
// persons with their distance bounds go to stderr.
void dump_chain(const std::string& dir, std::int64_t f, const safety::PersonChain& chain,
                const std::array<sim::RenderedCamera, 2>& cams) {
  for (std::size_t c = 0; c < 2; ++c) {
    cv::Mat3b vis = cams[c].image.clone();
    const cv::Mat1b& fg = chain.perception(c).foreground();
    const cv::Mat1b& rm = chain.robot_mask(c);
    for (int y = 0; y < vis.rows; ++y)
      for (int x = 0; x < vis.cols; ++x) {
        cv::Vec3b& p = vis(y, x);
        if (fg(y, x) == 255) p = cv::Vec3b(0, 0, 255);
        else if (fg(y, x) == 128) p = cv::Vec3b(0, 255, 255);
        else if (rm(y, x) != 0) p = cv::Vec3b(static_cast<std::uint8_t>(p[0] / 2 + 127), p[1], p[2]);
      }
    for (const vision::Track& tr : chain.perception(c).tracks()) {
      const cv::Scalar col = tr.support == vision::TrackSupport::kDetected ? cv::Scalar(0, 255, 0)
                             : tr.support == vision::TrackSupport::kHeld   ? cv::Scalar(255, 255, 0)
                                                                            : cv::Scalar(0, 0, 255);
      cv::rectangle(vis, tr.box, col, 1);
      cv::putText(vis, std::to_string(tr.id) + (tr.confirmed ? "" : "?") + (tr.artefact ? "a" : ""), tr.box.tl(),
                  cv::FONT_HERSHEY_PLAIN, 1.0, col);
    }
    const auto& persons = chain.result().persons;
    for (std::size_t i = 0; i < persons.size(); ++i)
      if (persons[i].track[c] >= 0)
        cv::circle(vis, cv::Point(static_cast<int>(persons[i].px[c].x()), static_cast<int>(persons[i].px[c].y())), 3,
                   cv::Scalar(255, 0, 255), -1);
    const std::string stem = dir + "/f" + std::to_string(f) + "_c" + std::to_string(c);
    cv::imwrite(stem + ".png", vis);
    cv::imwrite(stem + "_raw.png", chain.perception(c).raw_foreground());
    cv::imwrite(stem + "_mean.png", chain.perception(c).background().mean_image());
    // Per track: frame | raw foreground | model mean | final, around the box, 4x.
    for (const vision::Track& tr : chain.perception(c).tracks()) {
      const cv::Rect r = (tr.box + cv::Size(24, 24) - cv::Point(12, 12)) & cv::Rect(0, 0, vis.cols, vis.rows);
      if (r.empty()) continue;
      cv::Mat raw3, fin3, row;
      cv::cvtColor(chain.perception(c).raw_foreground()(r), raw3, cv::COLOR_GRAY2BGR);
      cv::cvtColor(chain.perception(c).foreground()(r), fin3, cv::COLOR_GRAY2BGR);
      cv::hconcat(std::vector<cv::Mat>{cams[c].image(r), raw3, chain.perception(c).background().mean_image()(r), fin3},
                  row);
      cv::resize(row, row, {}, 4.0, 4.0, cv::INTER_NEAREST);
      cv::imwrite(stem + "_t" + std::to_string(tr.id) + ".png", row);
    }
  }
  const auto& persons = chain.result().persons;
  for (std::size_t i = 0; i < persons.size(); ++i) {
    const auto& p = persons[i];
    std::fprintf(stderr, "dump f %lld person %zu tracks %d/%d cams %u lo %.3f hi %.3f px0 %.0f,%.0f px1 %.0f,%.0f\n",
                 static_cast<long long>(f), i, p.track[0], p.track[1], static_cast<unsigned>(p.input.cameras),
                 p.input.distance_lo_m, p.input.distance_hi_m, p.px[0].x(), p.px[0].y(), p.px[1].x(), p.px[1].y());
  }
  for (std::size_t c = 0; c < 2; ++c)
    for (const vision::Track& tr : chain.perception(c).tracks())
      std::fprintf(stderr, "dump f %lld cam %zu track %u conf %d art %d support %s box %d,%d %dx%d area %.0f "
                   "travel %.1f extent %.1f dyn %.2f relit %d bgshare %.2f age %.1f s\n",
                   static_cast<long long>(f), c, tr.id, tr.confirmed ? 1 : 0, tr.artefact ? 1 : 0,
                   vision::to_string(tr.support), tr.box.x, tr.box.y, tr.box.width, tr.box.height,
                   static_cast<double>(tr.area), static_cast<double>(tr.travel_px),
                   static_cast<double>(tr.extent_px), static_cast<double>(tr.dynamic_share), tr.relit ? 1 : 0, static_cast<double>(tr.background_share),
                   static_cast<double>((chain.result().t - tr.born).count()) * 1e-9);
  for (std::size_t c = 0; c < 2; ++c) {
    const auto& blobs = chain.perception(c).blobs();
    for (std::size_t i = 0; i < blobs.size(); ++i)
      std::fprintf(stderr, "dump f %lld cam %zu blob %zu cls %d supp %d box %d,%d %dx%d area %d robot %d dyn %.2f "
                   "structure %.2f relit %d\n",
                   static_cast<long long>(f), c, i, static_cast<int>(blobs[i].cls), blobs[i].suppressed ? 1 : 0,
                   blobs[i].box.x, blobs[i].box.y, blobs[i].box.width, blobs[i].box.height, blobs[i].area,
                   blobs[i].robot_area, static_cast<double>(blobs[i].dynamic_share),
                   static_cast<double>(blobs[i].structure_ncc), blobs[i].relit ? 1 : 0);
  }
}

struct FaultRecord {
  double t_s = 0.0;
  safety::Cause cause = safety::Cause::kNone;
};

int run_safety(const SafetyOptions& o) {
  auto opened = open_scenario_chain(o.scenario, false, false, o.second_mode);
  if (!opened) return fail(opened.error());
  const sim::ScenarioSpec* spec = &opened->spec;
  sim::Simulator& sim = *opened->sim;
  auto chain = std::move(opened->chain);
  if (!o.no_reference) {
    // The product path: the commissioning reference of the empty workspace, from a file (loaded and checked as
    // the daemon does) or recorded from the scenario with its people and faults removed.
    Expected<config::CommissioningReference, std::string> ref = unexpected(std::string());
    if (!o.reference_file.empty()) {
      const auto& m = sim.rig().cameras[0].model;
      auto l = config::load_reference(o.reference_file, {m.width(), m.height(), config::rig_checksum(sim.rig())});
      if (l) ref = std::move(*l);
      else ref = unexpected(l.error().message);
    } else {
      ref = record_sim_reference(*spec, chain->config(), o.reference_frames);
    }
    if (!ref) return fail(ref.error());
    if (auto a = apply_reference(*chain, *ref); !a) return fail(a.error());
  }
  safety::MonitorConfig mcfg = safety::default_monitor_config();
  mcfg.restart.automatic_restart = true;
  auto monr = safety::Monitor::create(mcfg);
  if (!monr) return fail("monitor: " + monr.error().message);
  const safety::Monitor& monitor = *monr;
  constexpr std::uint8_t kSpeedLevel = 1;

  std::array<sim::RenderedCamera, 2> out;
  sim::FrameTruth truth;
  sim.allocate(out, truth);
  const std::int64_t n = o.max_frames >= 0 ? std::min(o.max_frames, sim.frame_count()) : sim.frame_count();

  safety::MonitorState state = monitor.initial_state();
  safety::MonitorInputs in;
  safety::SafetyState prev_out = safety::SafetyState::kStop;
  safety::Cause prev_cause = safety::Cause::kStartup;
  struct PersonMemo {
    bool inside = false;       // true distance < P
    bool entry_open = false;   // an entry waiting for its deep frame
    bool seen = false;
  };
  std::map<int, PersonMemo> memo;
  std::uint64_t entries = 0, missed = 0, false_stops = 0, chain_errors = 0, protective_stops = 0;
  std::uint64_t false_startup_interlock = 0;
  bool episode_startup = false, episode_field = false;  // the current episode began at start-up / had kProtectiveField
  (void)prev_cause;
  double margin_min = std::numeric_limits<double>::infinity();
  std::vector<FaultRecord> faults;
  std::map<std::string, std::uint64_t> fault_frames;
  double step_s = 0.0;
  std::uint64_t steps = 0;
  bool in_episode = false, justified = false;
  std::uint64_t stop_episodes = 0;
  std::uint64_t frames_stop = 0, frames_slow = 0, frames_run = 0, frames_fault = 0;
  // Availability: persons the chain reports beyond the people in view (fragments, ghosts), and frames in which
  // it reports someone while nobody is in view at all (truth: a person with a pixel in either image).
  std::uint64_t excess_persons = 0, phantom_frames = 0, empty_frames = 0;

  for (std::int64_t f = 0; f < n; ++f) {
    sim.render(f, out, truth);
    const MonoTime now = truth.timestamp;
    auto r = chain->process(out[0].image, now, out[1].image, now, truth.joint_rad);
    for (std::size_t c = 0; c < 2; ++c) {
      in.cameras[c].present = true;
      in.cameras[c].sequence = static_cast<std::uint64_t>(truth.content_frame[c] + 1);
      in.cameras[c].captured_at = now;
    }
    if (r) {
      safety::fill_monitor_inputs(chain->result(), {now, now}, in);
    } else {
      ++chain_errors;
      safety::ChainResult empty;
      safety::fill_monitor_inputs(empty, {now, now}, in);
    }
    in.stereo_skew = Duration::zero();
    in.deadline_met = true;
    in.config_checksum = mcfg.diagnostics.expected_config_checksum;
    in.calibration_checksum = mcfg.diagnostics.expected_calibration_checksum;
    in.arm_status_present = true;
    in.arm.speed_level = kSpeedLevel;
    in.arm.joint_rad = truth.joint_rad;
    in.arm.received_at = now;
    const bool stopped = prev_out == safety::SafetyState::kStop || prev_out == safety::SafetyState::kFault;
    in.arm.state = stopped ? safety::ArmState::kStopped
                   : prev_out == safety::SafetyState::kSlow ? safety::ArmState::kSlowed
                                                            : safety::ArmState::kRunning;
    in.arm.stop_acknowledged = stopped;
    in.arm.slow_acknowledged = prev_out == safety::SafetyState::kSlow;

    const auto t0 = Clock::now();
    const safety::StepResult sr = monitor.step(state, in, now);
    step_s += std::chrono::duration<double>(Clock::now() - t0).count();
    ++steps;
    state = sr.state;
    const safety::Decision& d = sr.decision;
    const safety::SafetyState s = d.state;
    switch (s) {
      case safety::SafetyState::kRun: ++frames_run; break;
      case safety::SafetyState::kSlow: ++frames_slow; break;
      case safety::SafetyState::kStop: ++frames_stop; break;
      case safety::SafetyState::kFault: ++frames_fault; break;
    }
    const std::size_t set = std::min<std::size_t>(d.field_set, mcfg.zones.sets.size() - 1);
    const double P = mcfg.zones.sets[set].protective_m;
    const double S_s = mcfg.separation.levels[mcfg.zones.sets[set].speed_level].stop_distance_m;
    const bool stop_now = s == safety::SafetyState::kStop || s == safety::SafetyState::kFault;
    double min_truth = std::numeric_limits<double>::infinity();
    for (const auto& p : truth.people) min_truth = std::min(min_truth, p.min_distance_m);
    std::size_t in_view = 0;
    for (const auto& p : truth.people) in_view += (p.visible_pixels[0] > 0 || p.visible_pixels[1] > 0) ? 1u : 0u;
    if (in.persons.size() > in_view) excess_persons += in.persons.size() - in_view;
    if (in_view == 0) {
      ++empty_frames;
      if (!in.persons.empty()) ++phantom_frames;
    }

    // Entries and missed stops.
    for (const auto& p : truth.people) {
      PersonMemo& m = memo[p.id];
      const bool inside = p.min_distance_m < P;
      if (inside && (!m.inside || !m.seen)) {
        ++entries;
        m.entry_open = true;
      }
      if (m.entry_open && p.min_distance_m < P - S_s) {
        if (!stop_now) ++missed;
        m.entry_open = false;
      }
      if (!inside) m.entry_open = false;
      m.inside = inside;
      m.seen = true;
    }
    // Stop episodes.
    const bool field_stop = s == safety::SafetyState::kStop &&
                            (d.cause == safety::Cause::kProtectiveField || d.cause == safety::Cause::kRestartInterlock ||
                             d.cause == safety::Cause::kMinimumStopTime);
    if (field_stop && !in_episode) {
      in_episode = true;
      justified = false;
      episode_startup = stop_episodes == 0 && prev_cause == safety::Cause::kStartup;
      episode_field = false;
      ++stop_episodes;
      if (d.cause == safety::Cause::kProtectiveField) {
        ++protective_stops;
        if (std::isfinite(min_truth)) margin_min = std::min(margin_min, min_truth - P);
      }
    }
    if (in_episode && min_truth <= P + 0.5) justified = true;
    if (in_episode && d.cause == safety::Cause::kProtectiveField) episode_field = true;
    if (in_episode && !field_stop) {
      in_episode = false;
      if (!justified && episode_startup && !episode_field) ++false_startup_interlock;
      else if (!justified) ++false_stops;
    }
    if (s == safety::SafetyState::kFault) {
      ++fault_frames[hex(d.cause) + " " + safety::cause_message(d.cause)];
      if (prev_out != safety::SafetyState::kFault || d.cause != prev_cause) faults.push_back({now.seconds(), d.cause});
    }
    if (!o.dump_dir.empty() && f >= o.dump_from && (f - o.dump_from) % o.dump_every == 0) dump_chain(o.dump_dir, f, *chain, out);
    if (o.trace) {
      // Background events per camera: G global change, R return to the previous model, B phase 1 (building).
      char bg[2][4];
      for (std::size_t c = 0; c < 2; ++c) {
        const vision::BackgroundStep& b = chain->result().perception[c].background;
        std::snprintf(bg[c], sizeof bg[c], "%c%c%c", b.global_change ? 'G' : '-', b.returned_to_previous ? 'R' : '-',
                      b.phase == vision::BackgroundPhase::kBuilding ? 'B' : '-');
      }
      std::fprintf(stderr,
                   "f %lld t %.3f %s cause %s set %u min_mm %d truth %.3f persons %zu valid %d in_view %zu bg %s %s\n",
                   static_cast<long long>(f), now.seconds(), safety::to_string(s), hex(d.cause).c_str(),
                   static_cast<unsigned>(d.field_set), d.min_distance_mm, min_truth, in.persons.size(),
                   in.evidence_valid ? 1 : 0, in_view, bg[0], bg[1]);
    }
    prev_out = s;
    prev_cause = d.cause;
  }
  if (in_episode && !justified && episode_startup && !episode_field) ++false_startup_interlock;
  else if (in_episode && !justified) ++false_stops;
  const double dps = step_s > 0.0 ? static_cast<double>(steps) / step_s : 0.0;
  if (o.json) {
    JsonWriter j;
    j.field("scenario", spec->name).field("file", o.scenario).field("frames", n);
    j.field("protective_entries", entries).field("missed_stops", missed);
    j.field("stop_margin_m_min", std::isfinite(margin_min) ? margin_min : std::numeric_limits<double>::quiet_NaN());
    j.field("stop_episodes", stop_episodes).field("protective_stops", protective_stops);
    j.field("false_stops", false_stops).field("false_stops_startup_interlock", false_startup_interlock);
    j.field("false_stops_with_startup", false_stops + false_startup_interlock);
    j.begin_array("faults");
    for (const auto& fr : faults)
      j.begin_object().field("t_s", fr.t_s).field("cause", hex(fr.cause)).field("message",
                                                                             safety::cause_message(fr.cause)).end();
    j.end();
    j.begin_object("fault_frames");
    for (const auto& [k, v] : fault_frames) j.field(k, v);
    j.end();
    j.field("frames_run", frames_run).field("frames_slow", frames_slow).field("frames_stop", frames_stop);
    j.field("frames_fault", frames_fault);
    j.field("excess_persons_per_frame", steps > 0 ? static_cast<double>(excess_persons) / static_cast<double>(steps) : 0.0);
    j.field("empty_frames", empty_frames);
    j.field("phantom_frames", phantom_frames);
    j.field("chain_errors", chain_errors).field("decisions_per_s", dps);
    std::cout << j.str() << "\n";
  } else {
    std::printf("scenario %s: %lld frames\n", spec->name.c_str(), static_cast<long long>(n));
    std::printf("  protective_entries %llu missed_stops %llu stop_margin_m_min %.3f false_stops %llu "
                "(protective stops %llu)\n",
                static_cast<unsigned long long>(entries), static_cast<unsigned long long>(missed),
                std::isfinite(margin_min) ? margin_min : 0.0, static_cast<unsigned long long>(false_stops),
                static_cast<unsigned long long>(protective_stops));
    std::printf("  frames RUN %llu SLOW %llu STOP %llu FAULT %llu, chain errors %llu, %.0f decisions/s\n",
                static_cast<unsigned long long>(frames_run), static_cast<unsigned long long>(frames_slow),
                static_cast<unsigned long long>(frames_stop), static_cast<unsigned long long>(frames_fault),
                static_cast<unsigned long long>(chain_errors), dps);
    for (const auto& fr : faults)
      std::printf("  FAULT at %.3f s: %s %s\n", fr.t_s, hex(fr.cause).c_str(), safety::cause_message(fr.cause));
  }
  return 0;
}

}  // namespace

void register_safety(CLI::App& app, int& exit_code) {
  auto opts = std::make_shared<SafetyOptions>();
  CLI::App* cmd = app.add_subcommand("safety", "simulator -> person chain -> safety monitor on a fake clock");
  cmd->add_option("--scenario", opts->scenario, "simulator scenario TOML")->required()->check(CLI::ExistingFile);
  cmd->add_flag("--json", opts->json, "print one JSON object");
  cmd->add_option("--max-frames", opts->max_frames, "stop after this many frames");
  cmd->add_flag("--trace", opts->trace, "per-frame decisions on stderr");
  cmd->add_option("--dump-dir", opts->dump_dir, "write the chain's masks and tracks as PNGs here, persons on stderr")
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--dump-every", opts->dump_every, "dump every N-th frame")->check(CLI::PositiveNumber);
  cmd->add_option("--dump-from", opts->dump_from, "first frame dumped (then every --dump-every)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("--no-reference", opts->no_reference, "no commissioning reference (the model starts from frame 0)");
  cmd->add_option("--reference-frames", opts->reference_frames, "empty-room frames recorded into the reference")
      ->check(CLI::Range(2, 600));
  add_second_mode_option(cmd, opts->second_mode);
  cmd->add_option("--reference", opts->reference_file, "load this commissioning reference file (safety-eval reference)")
      ->check(CLI::ExistingFile);
  cmd->callback([opts, &exit_code] { exit_code = run_safety(*opts); });
}

}  // namespace safetyd::eval
