#include "daemon/pipeline_factory.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <optional>
#include <span>

#include "config/reference_file.hpp"
#include "config/scenario_loader.hpp"
#include "daemon/stdout_sink.hpp"
#include "drivers/camera/replay_sources.hpp"
#include "drivers/camera/sim_source.hpp"
#include "drivers/camera/stereo_pairer.hpp"
#include "drivers/camera/v4l2_source.hpp"
#include "drivers/can/can_stop_output.hpp"
#include "drivers/can/socketcan.hpp"
#include "drivers/can/receivers.hpp"
#include "drivers/gpio/gpiod_lines.hpp"
#include "config/calibration_io.hpp"
#include "safety/detectability.hpp"
#include "daemon/decision_log_writer.hpp"
#include "daemon/demo_recorder.hpp"
#include "daemon/incident_writer.hpp"
#include "daemon/realtime.hpp"
#include "daemon/safety_wiring.hpp"
#include "safety/monitor.hpp"
#include "safety/person_chain.hpp"

namespace safetyd::daemon {

void FpsMeter::add(MonoTime t) noexcept {
  if (have_ && t > last_) {
    const double inst = 1e9 / static_cast<double>((t - last_).count());
    fps_ = fps_ == 0.0 ? inst : 0.9 * fps_ + 0.1 * inst;
  }
  last_ = t;
  have_ = true;
}

namespace {

// Where the arm's joint angles and state come from. Polled twice per pipeline step on the pipeline thread: before
// perception (joints for the robot mask) and just before the monitor step (the newest state and acknowledgements).
class ArmFeed {
 public:
  virtual ~ArmFeed() = default;
  // The newest valid arm status at `now`, or none (the monitor's arm-status timeout then runs on the last one).
  // `commanded`: the decision in force, for a simulated controller that follows it.
  [[nodiscard]] virtual std::optional<safety::ArmStatus> poll(MonoTime now,
                                                              const safety::Decision& commanded) noexcept = 0;
  [[nodiscard]] virtual std::string describe() const = 0;
};

// The arm controller over the black-channel CAN protocol: ArmState + ArmJoints groups, validated
// (counter, CRC, inverted copy, SCT). The socket is the one the output cycle sends on (CAN_RAW is safe for one
// sender and one receiver thread); a transport error is reported to the validator and the status lapses.
class CanArmFeed final : public ArmFeed {
 public:
  CanArmFeed(drivers::can::CanTransport& t, const drivers::can::ProtocolConfig& pc, MonoTime start)
      : transport_(t), receiver_(pc, start) {}
  std::optional<safety::ArmStatus> poll(MonoTime now, const safety::Decision& /*commanded*/) noexcept override {
    for (int i = 0; i < 256; ++i) {  // bounded: a babbling bus cannot hold the pipeline
      auto rx = transport_.receive();
      if (!rx) {
        receiver_.report_transport_error();
        continue;
      }
      if (!rx->has_value()) break;
      (void)receiver_.feed(**rx);
    }
    (void)receiver_.poll(now);
    return receiver_.status();
  }
  std::string describe() const override { return "arm status over CAN (validated, SCT-supervised)"; }

 private:
  drivers::can::CanTransport& transport_;
  drivers::can::ArmStatusReceiver receiver_;
};

// The demo's stand-in for an arm controller: the scenario's joint angles (what the simulator renders), and a
// controller that acknowledges every command at once and reports the top speed level in RUN and level 0 while
// slowed. Said so in describe(): it proves nothing about a real arm's stopping.
class SimArmFeed final : public ArmFeed {
 public:
  SimArmFeed(const drivers::ThreadedSimStereoSource& src, std::uint8_t top_level) : src_(src), top_level_(top_level) {}
  std::optional<safety::ArmStatus> poll(MonoTime now, const safety::Decision& commanded) noexcept override {
    safety::ArmStatus a;
    a.joint_rad = src_.last_joints();
    a.received_at = now;
    switch (commanded.state) {
      case safety::SafetyState::kRun:
        a.state = safety::ArmState::kRunning;
        a.speed_level = top_level_;
        break;
      case safety::SafetyState::kSlow:
        a.state = safety::ArmState::kSlowed;
        a.speed_level = 0;
        a.slow_acknowledged = true;
        break;
      case safety::SafetyState::kStop:
      case safety::SafetyState::kFault:
        a.state = safety::ArmState::kStopped;
        a.speed_level = 0;
        a.stop_acknowledged = true;
        break;
    }
    return a;
  }
  std::string describe() const override {
    return "arm: simulated controller (scenario joint angles, acknowledges every command at once)";
  }

 private:
  const drivers::ThreadedSimStereoSource& src_;
  std::uint8_t top_level_;
};

// Cameras -> stereo pair -> checks -> PersonChain (perception x2, stereo, distance) -> Monitor -> Decision.
// Everything is built before the first step; a step allocates nothing.
class SafetyPipeline final : public Pipeline {
 public:
  struct Parts {
    std::shared_ptr<void> keep_alive;  // what the sources borrow (the simulator); destroyed after them
    std::array<std::unique_ptr<drivers::CameraSource>, 2> cams;
    std::unique_ptr<drivers::StereoSource> stereo;
    std::unique_ptr<ArmFeed> arm;  // may be null: no arm status, the monitor keeps the arm stopped
    std::unique_ptr<safety::PersonChain> chain;
    std::unique_ptr<safety::Monitor> monitor;
    safety::StartCondition start = safety::StartCondition::kClean;  // from the run marker (daemon/run_marker.hpp)
    std::shared_ptr<const config::DaemonConfig> config;  // the checksum is recomputed over its canonical text
    std::uint32_t calibration_checksum = 0;
    bool monotonic_timestamps = true;
    Duration processing_deadline{};
    std::string description;
    std::unique_ptr<IncidentWriter> incidents;  // daemon.recorder_folder: clips of every STOP/FAULT (may be null)
    std::unique_ptr<DemoRecorder> recorder;  // daemon.output_folder: demo artefacts (last: stopped first)
    std::unique_ptr<DecisionLogWriter> decisions;  // daemon.decision_log_folder: every step, replayable
  };

  SafetyPipeline(Parts parts, const MonotonicClock& clock) : p_(std::move(parts)), clock_(clock) {
    state_ = p_.monitor->initial_state(p_.start);
    last_.state = safety::SafetyState::kStop;
    last_.cause = safety::Cause::kStartup;
  }

  Expected<StepResult, PipelineErrc> step(Heartbeats& beats) override {
    StepResult r;
    auto got = p_.stereo->read(frames_);
    beats.beat(Stage::kCapture);  // the capture stage ran (a timeout is progress of the stage, not a hang)
    const MonoTime arrived = clock_.now();
    in_.evidence_valid = false;
    in_.persons.clear();
    in_.persons_overflow = false;
    in_.internal_fault = false;
    bool pair_ok = false;
    MonoTime captured = arrived;
    if (!got) {
      if (got.error() == drivers::CameraErrc::kEndOfStream) return unexpected(PipelineErrc::kSourceEnded);
      // No new frames: the cameras' newest entries stay as they were, so the diagnostics see them age out
      // (camera timeout) and the monitor stops, then faults.
    } else {
      pair_ok = true;
      for (std::size_t i = 0; i < 2; ++i) {
        auto& cam = in_.cameras[i];
        const bool good = static_cast<bool>(drivers::check_frame(frames_[i], p_.chain->rig().cameras[i].model.params().width,
                                                                 p_.chain->rig().cameras[i].model.params().height));
        pair_ok = pair_ok && good;
        fps_[i].add(arrived);  // arrival rate: replayed timestamps follow the schedule even when we fall behind
        r.cameras[i] = CameraStatus{good, fps_[i].fps(), ++frames_seen_[i]};
        cam.present = true;
        cam.sequence = frames_[i].sequence;
        cam.captured_at = p_.monotonic_timestamps ? std::min(frames_[i].timestamp, arrived) : arrived;
        cam.processed_ok = false;
        cam.health_ok = false;
        in_.pair_captured_at[i] = cam.captured_at;
      }
      captured = std::min(in_.cameras[0].captured_at, in_.cameras[1].captured_at);
      const MonoTime t1 = std::max(in_.cameras[0].captured_at, in_.cameras[1].captured_at);
      in_.stereo_skew = t1 - captured;
    }

    const MonoTime now_arm = clock_.now();
    if (p_.arm) {
      if (auto a = p_.arm->poll(now_arm, last_)) {
        in_.arm_status_present = true;
        in_.arm = *a;
      }
    }
    beats.beat(Stage::kPerception);
    bool chain_ok = false;
    const bool ran_chain = pair_ok && in_.arm_status_present;
    if (ran_chain) {
      const auto done = p_.chain->process(frames_[0].image, in_.cameras[0].captured_at, frames_[1].image,
                                          in_.cameras[1].captured_at, in_.arm.joint_rad);
      const std::array<MonoTime, 2> at{in_.cameras[0].captured_at, in_.cameras[1].captured_at};
      safety::fill_monitor_inputs(p_.chain->result(), at, in_);
      if (done) {
        chain_ok = true;
      } else {
        switch (done.error()) {
          case safety::ChainErrc::kTooManyPersons: in_.persons_overflow = true; break;
          case safety::ChainErrc::kBadFrame:
          case safety::ChainErrc::kBadJoints:
          case safety::ChainErrc::kTimeNotIncreasing: break;  // no evidence: STOP, then FAULT as it ages
          case safety::ChainErrc::kBadConfig:
          case safety::ChainErrc::kBadCalibration:
          case safety::ChainErrc::kPerception: in_.internal_fault = true; break;
        }
      }
    }
    if (pair_ok && !ran_chain) {
      // Without the chain (no arm status yet) the images are still checked, so a covered or frozen camera is a
      // fault with its own cause instead of hiding behind the missing arm.
      for (std::size_t i = 0; i < 2; ++i) {
        auto h = vision::compute_image_health(frames_[i].image, p_.chain->perception(i).valid_mask(),
                                              p_.chain->config().health);
        in_.cameras[i].health_ok = static_cast<bool>(h);
        if (h) in_.cameras[i].health = *h;
      }
    }
    // The arm status again, just before the monitor judges it: the joints above belong with the frames (the
    // robot mask), but the state, acknowledgements and their age must be the newest, not as old as perception
    // took (a slow step would otherwise age a fresh status past the arm-status timeout).
    if (p_.arm) {
      if (auto a = p_.arm->poll(clock_.now(), last_)) {
        in_.arm_status_present = true;
        in_.arm = *a;
      }
    }
    const MonoTime now = clock_.now();
    in_.deadline_met = pair_ok && now - captured <= p_.processing_deadline;
    in_.config_checksum = checksum32(config::fnv1a64(p_.config->canonical));
    in_.calibration_checksum = rig_checksum(p_.chain->rig());
    const auto out = p_.monitor->step(state_, in_, now);
    if (p_.decisions) p_.decisions->offer(safety::StepKind::kFrame, state_, in_, now, out);
    state_ = out.state;
    last_ = out.decision;
    beats.beat(Stage::kDecision);

    for (const auto& ev : out.events) {
      Event e;
      e.at = ev.at;
      e.state = ev.to;
      e.cause = ev.cause;
      e.track_id = ev.track_id;
      e.distance_mm = ev.distance_mm;
      e.field_set = ev.field_set;
      e.detail = ev.detail;
      switch (ev.kind) {
        case safety::EventKind::kFaultRaised:
          e.kind = EventKind::kFaultRaised;
          e.set_text(safety::cause_message(ev.cause));
          break;
        case safety::EventKind::kFieldSetSwitch: e.kind = EventKind::kFieldSetSwitch; break;
        case safety::EventKind::kSecondChannel: e.kind = EventKind::kSecondChannel; break;
        case safety::EventKind::kTransition:     // the output cycle reports what it actually sends
        case safety::EventKind::kFaultCleared:   // follows an accepted reset, which is reported by the runtime
        case safety::EventKind::kResetAccepted:
        case safety::EventKind::kResetRefused: continue;
      }
      if (!r.events.push_back(e)) ++r.events_dropped;
    }
    r.events_dropped += out.events_dropped;
    if (p_.incidents && pair_ok) {
      p_.incidents->offer(frames_[0].image, frames_[1].image, *p_.chain, out.decision,
                          std::span<const safety::Event>(out.events.begin(), out.events.size()), captured,
                          {frames_[0].sequence, frames_[1].sequence});
    }
    if (p_.recorder && pair_ok) p_.recorder->offer(frames_[0].image, frames_[1].image, *p_.chain, out.decision, captured);
    r.decision = out.decision;
    r.healthy_pair = pair_ok && chain_ok && p_.chain->result().evidence_valid;
    r.people_tracked = static_cast<int>(p_.chain->result().persons.size());
    r.latency = now - captured;
    return r;
  }

  ResetOutcome reset(MonoTime now) override {
    // The request is handled by a monitor step on the newest inputs, so the answer is the monitor's own.
    in_.reset.id += 1;
    in_.reset.source = safety::ResetSource::kSoftware;
    const auto out = p_.monitor->step(state_, in_, now);
    if (p_.decisions) p_.decisions->offer(safety::StepKind::kReset, state_, in_, now, out);
    state_ = out.state;
    last_ = out.decision;
    if (!out.reset.handled) return ResetOutcome{false, "reset not handled"};
    if (out.reset.accepted) return ResetOutcome{true, "accepted"};
    return ResetOutcome{false, safety::to_string(out.reset.refusal)};
  }

  std::string describe() const override { return p_.description; }

 private:
  Parts p_;
  const MonotonicClock& clock_;
  std::array<drivers::CameraFrame, 2> frames_{};
  std::array<FpsMeter, 2> fps_{};
  std::array<std::uint64_t, 2> frames_seen_{};
  safety::MonitorInputs in_{};
  safety::MonitorState state_{};
  safety::Decision last_{};
};

std::string camera_error(const char* what, const std::string& where, drivers::CameraErrc e) {
  return std::string(what) + " " + where + ": " + drivers::to_string(e);
}

}  // namespace

drivers::can::ProtocolConfig can_protocol(const config::DaemonConfig& cfg) {
  const auto& cc = cfg.outputs.can;
  drivers::can::ProtocolConfig pc;
  pc.command_base_id = cc.command_base_id;
  pc.arm_base_id = cc.arm_base_id;
  pc.connection_id = cc.connection_id;
  pc.cycle = cfg.timing.output_cycle;
  pc.srvt = cfg.timing.srvt;
  pc.sct = cfg.timing.sct;
  pc.resync_groups = static_cast<std::uint8_t>(cc.resync_groups);
  return pc;
}

Expected<std::unique_ptr<Pipeline>, std::string> make_pipeline(const config::DaemonConfig& cfg,
                                                               const MonotonicClock& clock,
                                                               drivers::can::CanTransport* arm_link,
                                                               safety::StartCondition start) {
  const auto& c = cfg.cameras;
  SafetyPipeline::Parts parts;
  parts.start = start;
  std::string desc;
  vision::StereoRig rig;
  std::string rig_desc;
  drivers::ThreadedSimStereoSource* sim_source = nullptr;
  std::uint8_t top_level = 0;
  for (const auto& l : cfg.robot.speed_levels) top_level = std::max(top_level, static_cast<std::uint8_t>(l.level));

  // Calibration files, where the config names them (required for real cameras, optional for the simulator).
  bool have_files = !c.camera[0].calibration.empty() && !c.camera[1].calibration.empty();
  if (have_files) {
    for (std::size_t i = 0; i < 2; ++i) {
      auto cam = config::load_camera_yaml(c.camera[i].calibration, config::PoseRequirement::kRequired);
      if (!cam) return unexpected("calibration " + cam.error().to_string());
      rig.cameras[i] = cam->calibration;
      const auto& pp = rig.cameras[i].model.params();
      if (pp.width != c.width || pp.height != c.height) {
        return unexpected("calibration " + c.camera[i].calibration + " is for " + std::to_string(pp.width) + "x" +
                          std::to_string(pp.height) + " images, the config declares " + std::to_string(c.width) +
                          "x" + std::to_string(c.height));
      }
    }
    rig_desc = "calibration " + c.camera[0].calibration + ", " + c.camera[1].calibration;
  } else if (c.source != config::CameraSourceKind::kSim) {
    return unexpected(std::string("cameras.camera[].calibration is required for source ") + config::to_string(c.source) +
                      ": without a calibration no distance can be measured");
  }

  switch (c.source) {
    case config::CameraSourceKind::kV4l2: {
      for (std::size_t i = 0; i < 2; ++i) {
        drivers::V4l2Config vc;
        vc.device = c.camera[i].device;
        vc.width = c.width;
        vc.height = c.height;
        vc.fps = c.fps;
        auto src = std::make_unique<drivers::V4l2Source>(vc, clock);
        if (auto o = src->open(); !o) return unexpected(camera_error("camera", vc.device, o.error()));
        parts.cams[i] = std::move(src);
      }
      desc = "source v4l2 (" + c.camera[0].device + ", " + c.camera[1].device + ")";
      break;
    }
    case config::CameraSourceKind::kReplay:
    case config::CameraSourceKind::kCdnet: {
      drivers::ReplayTiming timing;
      timing.fps = c.fps;
      timing.start = clock.now();
      timing.pace = c.realtime;
      timing.clock = &clock;
      parts.monotonic_timestamps = c.realtime;
      for (std::size_t i = 0; i < 2; ++i) {
        const std::string pattern = c.source == config::CameraSourceKind::kCdnet
                                        ? c.camera[i].folder + "/input/in%06d.jpg"
                                        : c.camera[i].folder + "/%06d.png";
        const int first = c.source == config::CameraSourceKind::kCdnet ? 1 : 0;
        auto src = drivers::ImageSequenceSource::open(pattern, first, timing);
        if (!src) return unexpected(camera_error("replay", pattern, src.error()));
        parts.cams[i] = std::move(*src);
      }
      desc = std::string("source ") + config::to_string(c.source) + " (" + c.camera[0].folder + ", " +
             c.camera[1].folder + ")";
      break;
    }
    case config::CameraSourceKind::kSim: {
      auto spec = config::load_scenario(c.scenario);
      if (!spec) return unexpected("scenario " + spec.error().to_string());
      const auto& in = spec->rig.intrinsics;
      if (in.width != c.width || in.height != c.height) {
        return unexpected("scenario " + c.scenario + " renders " + std::to_string(in.width) + "x" +
                          std::to_string(in.height) + ", the config declares cameras.width/height " +
                          std::to_string(c.width) + "x" + std::to_string(c.height));
      }
      if (std::abs(spec->fps - c.fps) > 1e-6 * c.fps) {
        return unexpected("scenario " + c.scenario + " runs at " + std::to_string(spec->fps) +
                          " fps, the config declares cameras.fps " + std::to_string(c.fps));
      }
      SimRobotFacts facts{spec->base.length_m, spec->base.width_m, spec->base.height_m,
                          spec->arm.mount_m.x(), spec->arm.mount_m.y(), spec->arm.mount_m.z(),
                          spec->arm.radius_m, spec->arm.tool_length_m};
      if (spec->base.shape != sim::BaseShape::kBox) {
        return unexpected("scenario " + c.scenario + " renders a cylindrical base; the robot config describes a box");
      }
      if (const std::string diff = compare_robot(cfg.robot, facts); !diff.empty()) {
        return unexpected("the configured robot is not the scenario's (" + diff + ")");
      }
      auto created = sim::Simulator::create(*spec);
      if (!created) return unexpected("simulator: " + created.error().message);
      auto simulator = std::make_shared<sim::Simulator>(std::move(*created));
      if (!have_files) {
        rig = simulator->rig();
        rig_desc = "calibration: the simulator's true rig";
      }
      drivers::ReplayTiming timing;
      timing.fps = c.fps;
      timing.start = clock.now();
      timing.pace = c.realtime;
      timing.clock = &clock;
      timing.time_scale = c.sim_time_scale;
      auto source = std::make_unique<drivers::ThreadedSimStereoSource>(*simulator, timing, cfg.diagnostics.camera_timeout);
      set_thread_name(source->render_thread(), "sd-sim-render");
      if (c.sim_render_fifo_priority > 0) {
        // The simulated cameras, like real ones, must not be delayed by the host's other work (soaks).
        if (auto r = set_fifo_priority(source->render_thread(), c.sim_render_fifo_priority); !r)
          return unexpected("simulator render thread: " + r.error());
      }
      sim_source = source.get();
      parts.stereo = std::move(source);
      parts.keep_alive = simulator;
      parts.monotonic_timestamps = c.realtime;
      // The scene's clock origin (frame n is due at origin + n / fps), so a test can put the scene's truth (a
      // person's entry time) beside other monotonic times, e.g. the arm controller's standstill (docs/hil.md).
      char origin[64];
      std::snprintf(origin, sizeof origin, "; scene clock origin at monotonic %.3f s", timing.start.seconds());
      char scale[48] = "";
      if (c.sim_time_scale != 1.0) std::snprintf(scale, sizeof scale, ", paced at %.2fx real time", c.sim_time_scale);
      desc = "source sim (scenario " + c.scenario + ", " + std::to_string(simulator->frame_count()) +
             " frames, rendered in-process on its own thread" + scale + origin + ")";
      break;
    }
  }
  if (!parts.stereo) {
    drivers::PairerConfig pc;
    pc.max_skew = c.max_stereo_skew;
    parts.stereo = std::make_unique<drivers::StereoPairer>(*parts.cams[0], *parts.cams[1], pc);
  }

  const double baseline = (rig.cameras[0].T_robot_camera.translation() - rig.cameras[1].T_robot_camera.translation()).norm();
  if (std::abs(baseline - c.baseline_m) > 0.01) {
    return unexpected("the calibrated baseline is " + std::to_string(baseline) + " m, cameras.baseline_m declares " +
                      std::to_string(c.baseline_m) + " m (more than 1 cm apart: wrong calibration or rig)");
  }

  const safety::ChainConfig chain_cfg = to_chain_config(cfg);
  // Installation check: the detection capability the separation distance assumes (ISO 13855's d) must be
  // resolved by this rig and the perception's size limits out to the largest field's edge.
  std::string detect_desc;
  {
    double field = 0.0;
    for (const auto& f : cfg.zones.field_sets) field = std::max({field, f.warning_m, f.protective_m});
    safety::DetectabilityParams dp;
    dp.detection_capability_m = cfg.perception.detection_capability_mm * 1e-3;
    dp.monitored_radius_m = safety::monitored_radius_m(chain_cfg.robot, field);
    dp.min_blob_px = cfg.perception.min_blob_px;
    auto dr = safety::check_detectability(rig, dp);
    if (!dr) return unexpected(std::string("installation check: invalid parameters"));
    char buf[512];
    std::snprintf(buf, sizeof buf,
                  "a %.0f mm object (perception.detection_capability_mm) %.2f m from the robot origin (the largest "
                  "field %.2f m plus the robot's reach), %.2f m up, covers %.0f px (%.1f px across) in the better "
                  "camera",
                  cfg.perception.detection_capability_mm, dp.monitored_radius_m, field, dr->worst_point.z(),
                  dr->worst_area_px, dr->worst_width_px);
    if (!dr->ok) {
      return unexpected(std::string("installation check: ") + buf + ", below perception.min_blob_px " +
                        std::to_string(cfg.perception.min_blob_px) +
                        " (or under 3 px across, which the opening erases): lower min_blob_px, use a higher "
                        "resolution, or make the fields smaller");
    }
    detect_desc = std::string("detection capability: ") + buf + " at the worst place (min_blob_px " +
                  std::to_string(cfg.perception.min_blob_px) + ")";
  }

  auto chain = safety::PersonChain::create(rig, chain_cfg);
  if (!chain) return unexpected(std::string("perception chain: ") + safety::to_string(chain.error()));
  parts.chain = std::make_unique<safety::PersonChain>(std::move(*chain));
  parts.calibration_checksum = rig_checksum(rig);
  std::string ref_desc = "no commissioning reference (the background model starts from the first frame)";
  if (!cfg.perception.reference_file.empty()) {
    // Fail closed: a reference of another size or calibration, or a damaged one, refuses the start.
    const auto& m0 = rig.cameras[0].model;
    const auto& m1 = rig.cameras[1].model;
    if (m0.width() != m1.width() || m0.height() != m1.height())
      return unexpected(std::string("perception.reference_file: the two cameras differ in size"));
    auto ref = config::load_reference(cfg.perception.reference_file,
                                      {m0.width(), m0.height(), parts.calibration_checksum});
    if (!ref) return unexpected("perception.reference_file: " + ref.error().message);
    for (std::size_t cam = 0; cam < 2; ++cam) {
      const auto& rc = ref->cameras[cam];
      if (auto st = parts.chain->set_reference(cam, rc.mean, rc.sigma, rc.known); !st)
        return unexpected("perception.reference_file: camera " + std::to_string(cam) + ": " + safety::to_string(st.error()));
    }
    ref_desc = "commissioning reference " + cfg.perception.reference_file + " (" + std::to_string(ref->frames) + " frames)";
  }
  auto monitor = safety::Monitor::create(to_monitor_config(cfg, parts.calibration_checksum));
  if (!monitor) return unexpected("safety monitor: " + monitor.error().message);
  parts.monitor = std::make_unique<safety::Monitor>(std::move(*monitor));
  if (!cfg.daemon.decision_log_folder.empty()) {
    safety::DecisionLogHeader h;
    h.config_checksum = cfg.checksum;
    h.calibration_checksum = parts.calibration_checksum;
    h.monitor = parts.monitor->config();
    DecisionLogOptions o;
    o.folder = cfg.daemon.decision_log_folder;
    o.file_bytes = static_cast<std::uint64_t>(cfg.daemon.decision_log_file_mb) << 20;
    o.keep_files = static_cast<std::uint32_t>(cfg.daemon.decision_log_files);
    auto w = DecisionLogWriter::open(o, h);
    if (!w) return unexpected(w.error());
    parts.decisions = std::move(*w);
  }

  std::string arm_desc;
  if (arm_link != nullptr) {
    parts.arm = std::make_unique<CanArmFeed>(*arm_link, can_protocol(cfg), clock.now());
  } else if (sim_source != nullptr) {
    parts.arm = std::make_unique<SimArmFeed>(*sim_source, top_level);
  }
  arm_desc = parts.arm ? parts.arm->describe() : "arm: no status source (the arm stays stopped)";
  parts.config = std::make_shared<const config::DaemonConfig>(cfg);
  parts.processing_deadline = cfg.timing.processing_deadline;
  std::string artefacts;
  if (!cfg.daemon.output_folder.empty()) {
    std::vector<DemoZones> zones;
    for (const auto& f : cfg.zones.field_sets) zones.push_back(DemoZones{f.protective_m, f.warning_m});
    auto rec = DemoRecorder::open(cfg.daemon.output_folder, rig, c.fps, std::move(zones),
                                  parts.chain->config().robot.base);
    if (!rec) return unexpected(rec.error());
    parts.recorder = std::move(*rec);
    artefacts = "; annotated video and distance plot to " + cfg.daemon.output_folder;
  }
  if (!cfg.daemon.recorder_folder.empty() && cfg.daemon.recorder_seconds > 0.0) {
    IncidentConfig ic;
    ic.folder = cfg.daemon.recorder_folder;
    ic.history_s = cfg.daemon.recorder_seconds;
    ic.fps = c.fps;
    ic.size = cv::Size(c.width, c.height);
    ic.rig = rig;
    for (const auto& f : cfg.zones.field_sets) ic.zones.push_back(DemoZones{f.protective_m, f.warning_m});
    ic.base = parts.chain->config().robot.base;
    auto inc = IncidentWriter::open(ic);
    if (!inc) return unexpected(inc.error());
    artefacts += "; incident clips (" + std::to_string((*inc)->ring_pairs()) + " pairs in the ring) to " +
                 cfg.daemon.recorder_folder;
    parts.incidents = std::move(*inc);
  }
  if (parts.decisions) artefacts += "; decision log to " + cfg.daemon.decision_log_folder;
  parts.description = desc + "; " + rig_desc + "; " + ref_desc + "; " + detect_desc +
                      "; perception x2, stereo, distance, safety monitor; " + arm_desc + artefacts;
  return std::unique_ptr<Pipeline>(std::make_unique<SafetyPipeline>(std::move(parts), clock));
}

Expected<BuiltOutputs, std::string> make_outputs(const config::DaemonConfig& cfg, const MonotonicClock& clock) {
  BuiltOutputs out;
  const Duration max_age = config::derive_timing(cfg).decision_max_age;
  if (cfg.outputs.can.enabled) {
    const auto& cc = cfg.outputs.can;
    const drivers::can::ProtocolConfig pc = can_protocol(cfg);
    if (auto v = drivers::can::validate(pc); !v) {
      return unexpected(std::string("outputs.can: protocol configuration rejected: ") +
                        drivers::can::to_string(v.error()));
    }
    drivers::can::SocketCanConfig sc;
    sc.interface = cc.interface;
    sc.receive_ids = drivers::can::monitor_receive_ids(pc);
    auto transport = drivers::can::SocketCanTransport::open(sc, clock);
    if (!transport) return unexpected("outputs.can " + cc.interface + ": " + transport.error().message);
    std::shared_ptr<drivers::can::SocketCanTransport> t(std::move(*transport));
    out.owned.push_back(
        std::make_unique<drivers::can::CanStopOutput>(*t, pc, checksum32(cfg.checksum), clock, max_age));
    out.can = t.get();
    out.devices.push_back(t);
    out.description += "can " + cc.interface + "; ";
  }
  if (cfg.outputs.gpio.enabled) {
    const auto& g = cfg.outputs.gpio;
    drivers::gpio::GpioLinesConfig lc;
    auto line = [&](int offset) {
      drivers::gpio::LineConfig l;
      l.chip = g.chip;
      l.offset = static_cast<unsigned>(offset);
      l.active_low = g.active_low;
      return l;
    };
    lc.permission_a = line(g.permission_a_line);
    lc.permission_b = line(g.permission_b_line);
    lc.full_speed = line(g.full_speed_line);
    lc.feedback_a = line(g.feedback_a_line);
    lc.feedback_b = line(g.feedback_b_line);
    if (g.feedback_full_speed_line >= 0) lc.feedback_full_speed = line(g.feedback_full_speed_line);
    lc.edm = line(g.edm_line);
    lc.reset = line(g.reset_line);
    auto lines = drivers::gpio::GpiodLines::open(lc);
    if (!lines) return unexpected("outputs.gpio " + g.chip + ": " + lines.error().message);
    std::shared_ptr<drivers::gpio::GpiodLines> l(std::move(*lines));
    drivers::gpio::DualChannelTiming timing;
    timing.readback_settle = g.readback_settle;
    timing.discrepancy_time = g.discrepancy_time;
    timing.edm_confirm = g.edm_time;
    timing.reset_min = g.reset_min_press;
    timing.reset_max = g.reset_max_press;
    auto gpio = std::make_unique<drivers::gpio::GpioStopOutput>(*l, timing, clock, max_age);
    out.gpio = gpio.get();
    out.owned.push_back(std::move(gpio));
    out.devices.push_back(l);
    out.description += "gpio " + g.chip + "; ";
  }
  if (cfg.outputs.stdout_sink) {
    auto s = std::make_unique<StdoutSink>();
    out.stdout_sink = s.get();
    out.owned.push_back(std::move(s));
    out.description += "stdout; ";
  }
  if (out.owned.empty()) return unexpected(std::string("no output channel is enabled"));
  return out;
}

}  // namespace safetyd::daemon
