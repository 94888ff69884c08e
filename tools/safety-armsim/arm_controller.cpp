#include "tools/safety-armsim/arm_controller.hpp"

#include <algorithm>
#include <cmath>

namespace safetyd::armsim {

using drivers::can::CanErrc;
using drivers::can::FeedKind;
using drivers::can::LinkErrc;
using safety::ArmState;
using safety::SafetyState;

const char* to_string(ArmFault f) noexcept {
  switch (f) {
    case ArmFault::kIgnoreStop: return "ignore_stop";
    case ArmFault::kNoAck: return "no_ack";
    case ArmFault::kSilent: return "silent";
    case ArmFault::kInternalFault: return "internal_fault";
    case ArmFault::kFreezeJoints: return "freeze_joints";
    case ArmFault::kFeedbackAStuck: return "feedback_a_stuck";
    case ArmFault::kFeedbackBStuck: return "feedback_b_stuck";
    case ArmFault::kContactorWelded: return "contactor_welded";
  }
  return "invalid";
}

std::optional<ArmFault> parse_arm_fault(const std::string& s) noexcept {
  for (int i = 0; i <= static_cast<int>(ArmFault::kContactorWelded); ++i) {
    const auto f = static_cast<ArmFault>(i);
    if (s == to_string(f)) return f;
  }
  return std::nullopt;
}

namespace {

[[nodiscard]] const char* arm_state_name(ArmState s) noexcept {
  switch (s) {
    case ArmState::kRunning: return "RUNNING";
    case ArmState::kSlowed: return "SLOWED";
    case ArmState::kStopping: return "STOPPING";
    case ArmState::kStopped: return "STOPPED";
    case ArmState::kFault: return "FAULT";
  }
  return "INVALID";
}

[[nodiscard]] bool counts_as_lost_frames(CanErrc e) noexcept {
  // Warnings and lost arbitration do not lose frames; everything else may have.
  return e != CanErrc::kErrorWarning && e != CanErrc::kLostArbitration;
}

constexpr std::size_t kMaxFramesPerStep = 512;

}  // namespace

ArmController::ArmController(const ArmControllerConfig& config, drivers::can::CanTransport& rx,
                             drivers::can::CanTransport& tx, Timeline& timeline, MonoTime start,
                             FaultInjectingTransport* injector)
    : config_(config),
      rx_(rx),
      tx_(tx),
      timeline_(timeline),
      injector_(injector),
      receiver_(config.protocol, config.expected_config_checksum, start),
      model_(config.model),
      stop_demanded_at_(start) {
  JsonFields f;
  f.integer("command_base_id", config.protocol.command_base_id)
      .integer("arm_base_id", config.protocol.arm_base_id)
      .integer("connection_id", config.protocol.connection_id)
      .num("sct_s", std::chrono::duration<double>(config.protocol.sct).count())
      .num("srvt_s", std::chrono::duration<double>(config.protocol.srvt).count())
      .boolean("config_checked", config.expected_config_checksum.has_value())
      // The clock's own reading at t = 0, so the timeline can be put beside other programs' monotonic times.
      .num("clock_s", start.seconds());
  if (config.expected_config_checksum) f.integer("expected_config_checksum", *config.expected_config_checksum);
  for (std::size_t i = 0; i < config.model.levels.size(); ++i) {
    const SpeedLevel& l = config.model.levels[i];
    const std::string p = "level" + std::to_string(i);
    f.num(p + "_max_scale", l.max_scale).num(p + "_stop_time_s", l.stop_time_s).num(p + "_stop_rad", l.stop_distance_rad);
  }
  timeline_.emit(start, "start", f);
}

bool ArmController::arm_fault_active(ArmFault fault, MonoTime now) const noexcept {
  for (const ArmFaultWindow& w : arm_faults_) {
    if (w.fault == fault && now >= w.start && (w.duration == Duration::zero() || now < w.start + w.duration)) {
      return true;
    }
  }
  return false;
}

void ArmController::drain(MonoTime now) {
  for (std::size_t i = 0; i < kMaxFramesPerStep; ++i) {
    auto got = rx_.receive();
    if (!got) {
      ++transport_errors_;
      timeline_.emit(now, "transport_error",
                     JsonFields().str("code", drivers::can::to_string(got.error().code))
                         .integer("errno", got.error().sys_errno)
                         .integer("detail", got.error().detail));
      if (counts_as_lost_frames(got.error().code)) receiver_.report_transport_error();
      continue;
    }
    if (!got->has_value()) return;
    const drivers::can::RxFrame& rx = **got;
    ++frames_rx_;
    const auto out = receiver_.feed(rx);
    if (out.kind == FeedKind::kError) {
      ++link_errors_;
      timeline_.emit(now, "link_error",
                     JsonFields().str("code", drivers::can::to_string(out.error))
                         .str("message", drivers::can::to_string(out.message))
                         .integer("can_id", rx.frame.id)
                         .integer("counter", rx.frame.len >= 3 ? rx.frame.data[2] : -1));
    } else if (out.kind == FeedKind::kGroupComplete) {
      ++groups_rx_;
      const drivers::can::SafetyCommandMsg& cmd = receiver_.last_valid();
      if (!last_logged_command_ || !(*last_logged_command_ == cmd)) {
        last_logged_command_ = cmd;
        timeline_.emit(now, "command",
                       JsonFields().str("cmd", safety::to_string(cmd.command))
                           .integer("speed", cmd.speed_percent)
                           .integer("min_distance_mm", cmd.min_distance_mm)
                           .integer("field_set", cmd.field_set)
                           .integer("cause", static_cast<std::int64_t>(cmd.cause))
                           .integer("config_checksum", cmd.config_checksum)
                           .integer("counter", receiver_.validator().group_counter())
                           .integer("rx_kernel_ns", receiver_.validator().completing_frame().kernel_ns));
      }
    }
  }
}

void ArmController::send_status(MonoTime now) {
  drivers::can::ArmStatusMsg msg;
  msg.state = state_;
  msg.speed_level = static_cast<std::uint8_t>(model_.level());
  const bool no_ack = arm_fault_active(ArmFault::kNoAck, now);
  msg.stop_acknowledged = !no_ack && state_ == ArmState::kStopped && stop_demanded_;
  const auto cmd = receiver_.effective();
  msg.slow_acknowledged = !no_ack && !stop_demanded_ && cmd.command == SafetyState::kSlow &&
                          model_.scale() <= static_cast<double>(cmd.speed_percent) / 100.0 + 1e-6;
  msg.command_counter = receiver_.validator().group_counter();
  msg.arm_link_error = receiver_.healthy() ? LinkErrc::kNone : receiver_.validator().last_error();
  msg.speed_percent = static_cast<std::uint8_t>(std::lround(model_.scale() * 100.0));
  msg.joint_rad = model_.joints();
  const auto payloads = drivers::can::encode_arm_status(msg);
  if (!payloads) {
    timeline_.emit(now, "encode_error", JsonFields().str("code", drivers::can::to_string(payloads.error())));
    return;
  }
  const auto frames =
      drivers::can::build_group_frames(config_.protocol, drivers::can::Group::kArmStatus, *payloads, status_counter_++);
  for (const auto& f : frames) {
    const auto sent = tx_.send(f);
    if (!sent) {
      ++send_errors_;
      timeline_.emit(now, "send_error",
                     JsonFields().str("code", drivers::can::to_string(sent.error().code)).integer("errno", sent.error().sys_errno));
      break;
    }
  }
  ++status_sent_count_;
  if (config_.log_status) {
    JsonFields f;
    f.str("state", arm_state_name(state_)).integer("level", msg.speed_level).num("scale", model_.scale());
    for (std::size_t j = 0; j < msg.joint_rad.size(); ++j) f.num("q" + std::to_string(j + 1), msg.joint_rad[j]);
    timeline_.emit(now, "status", f);
  }
}

void ArmController::step(MonoTime now) {
  const Duration dt = stepped_ ? now - last_step_ : Duration::zero();
  stepped_ = true;
  last_step_ = now;

  if (injector_ != nullptr) {
    injector_->tick();
    for (const auto& a : injector_->take_applied()) {
      timeline_.emit(a.at, "inject", JsonFields().str("kind", to_string(a.kind)).integer("counter", a.counter));
    }
  }

  drain(now);
  if (const LinkErrc e = receiver_.poll(now); e != LinkErrc::kNone) {
    ++link_errors_;
    timeline_.emit(now, "link_error", JsonFields().str("code", drivers::can::to_string(e)));
  }
  const bool healthy = receiver_.healthy();
  if (healthy != was_healthy_) {
    timeline_.emit(now, healthy ? "link_ok" : "link_lost",
                   JsonFields().str("last_error", drivers::can::to_string(receiver_.validator().last_error())));
    if (!healthy && config_.restart_needs_stop_command) awaiting_stop_command_ = true;
    was_healthy_ = healthy;
  }

  // What to do: the effective command is STOP whenever the link is not healthy.
  const drivers::can::SafetyCommandMsg cmd = receiver_.effective();
  const bool stop_cmd = cmd.command == SafetyState::kStop || cmd.command == SafetyState::kFault;
  if (healthy && stop_cmd) awaiting_stop_command_ = false;
  const char* reason = nullptr;
  if (!healthy) {
    reason = "link";
  } else if (stop_cmd) {
    reason = "command";
  } else if (awaiting_stop_command_) {
    reason = "restart_needs_stop";
  }
  const bool internal_fault = arm_fault_active(ArmFault::kInternalFault, now);
  if (internal_fault) reason = "arm_fault";
  bool stop = reason != nullptr;
  double target = stop ? 0.0 : static_cast<double>(cmd.speed_percent) / 100.0;
  if (arm_fault_active(ArmFault::kIgnoreStop, now)) {
    stop = false;
    target = model_.scale();
  }
  // The hard-wired channel acts below the controller's software: no power, no motion.
  if (!hw_powered_ && !stop) {
    stop = true;
    reason = "gpio";
  }
  if (!hw_full_speed_ && config_.model.levels.size() > 1) target = std::min(target, config_.model.levels[1].max_scale);

  if (stop && !stop_demanded_) {
    stop_demanded_at_ = now;
    stop_reason_ = reason;
  }
  stop_demanded_ = stop;

  model_.set_frozen_report(arm_fault_active(ArmFault::kFreezeJoints, now));
  if (dt > Duration::zero()) model_.step(now, dt, target, stop);

  if (model_.stopping() && !was_stopping_) {
    const StopRecord& s = model_.last_stop();
    timeline_.emit(now, "stop_begin",
                   JsonFields().str("reason", stop_reason_)
                       .num("scale", s.start_scale)
                       .integer("level", static_cast<std::int64_t>(s.level))
                       .num("limit_time_s", s.limit_time_s)
                       .num("limit_rad", s.limit_distance_rad)
                       .num("since_request_s", std::chrono::duration<double>(now - stop_demanded_at_).count()));
  }
  if (!model_.stopping() && was_stopping_) {
    const StopRecord& s = model_.last_stop();
    const double stop_time = std::chrono::duration<double>(s.end - s.begin).count();
    ++stops_completed_;
    timeline_.emit(now, "stop_end",
                   JsonFields().num("stop_time_s", stop_time)
                       .num("travel_rad", s.travel_rad)
                       .integer("level", static_cast<std::int64_t>(s.level))
                       .num("limit_time_s", s.limit_time_s)
                       .num("limit_rad", s.limit_distance_rad)
                       .boolean("within_limits", stop_time <= s.limit_time_s + 1e-6 &&
                                                     s.travel_rad <= s.limit_distance_rad + 1e-9)
                       .num("since_request_s", std::chrono::duration<double>(now - stop_demanded_at_).count()));
  }
  was_stopping_ = model_.stopping();

  ArmState st = ArmState::kRunning;
  if (internal_fault) {
    st = ArmState::kFault;
  } else if (model_.stopping()) {
    st = ArmState::kStopping;
  } else if (model_.at_standstill() && stop_demanded_) {
    st = ArmState::kStopped;
  } else if (cmd.command == SafetyState::kSlow && !stop_demanded_ &&
             model_.scale() <= static_cast<double>(cmd.speed_percent) / 100.0 + 1e-6) {
    st = ArmState::kSlowed;
  }
  if (internal_fault && model_.stopping()) st = ArmState::kFault;
  if (st != state_ || !state_logged_) {
    state_ = st;
    state_logged_ = true;
    timeline_.emit(now, "arm_state", JsonFields().str("state", arm_state_name(st)).num("scale", model_.scale()));
  }

  if (!arm_fault_active(ArmFault::kSilent, now) && (!status_sent_ || now - last_status_ >= config_.status_cycle)) {
    status_sent_ = true;
    last_status_ = now;
    send_status(now);
  }
}

void ArmController::finish(MonoTime now) {
  JsonFields f;
  f.integer("frames_rx", static_cast<std::int64_t>(frames_rx_))
      .integer("groups_rx", static_cast<std::int64_t>(groups_rx_))
      .integer("link_errors", static_cast<std::int64_t>(link_errors_))
      .integer("transport_errors", static_cast<std::int64_t>(transport_errors_))
      .integer("status_sent", static_cast<std::int64_t>(status_sent_count_))
      .integer("send_errors", static_cast<std::int64_t>(send_errors_))
      .integer("stops_completed", static_cast<std::int64_t>(stops_completed_))
      .str("state", arm_state_name(state_));
  for (std::size_t i = 1; i < drivers::can::kLinkErrcCount; ++i) {
    const auto e = static_cast<LinkErrc>(i);
    if (const auto n = receiver_.validator().error_count(e); n != 0) f.integer(std::string("n_") + drivers::can::to_string(e), n);
  }
  timeline_.emit(now, "end", f);
}

}  // namespace safetyd::armsim
