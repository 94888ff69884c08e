#include "drivers/can/can_stop_output.hpp"

#include <algorithm>

namespace safetyd::drivers::can {

CanStopOutput::CanStopOutput(CanTransport& transport, const ProtocolConfig& protocol, std::uint32_t config_checksum,
                             const MonotonicClock& clock, Duration max_decision_age) noexcept
    : transport_(transport),
      protocol_(protocol),
      clock_(clock),
      max_decision_age_(max_decision_age),
      config_checksum_(config_checksum) {}

Expected<SafetyCommandMsg, LinkErrc> CanStopOutput::to_message(const safety::Decision& d, MonoTime now) const noexcept {
  using safety::SafetyState;
  SafetyCommandMsg msg;
  msg.command = d.state;
  msg.cause = d.cause;
  if (latched_stop_.load()) {
    msg.command = SafetyState::kStop;
    msg.cause = safety::Cause::kInternalPanic;
  } else if (max_decision_age_ > Duration::zero() && now - d.made_at > max_decision_age_) {
    msg.command = safety::most_severe(d.state, SafetyState::kStop);
    msg.cause = safety::Cause::kStaleDecision;
  }
  const bool stopping = msg.command == SafetyState::kStop || msg.command == SafetyState::kFault;
  msg.speed_percent = stopping ? std::uint8_t{0} : d.speed_percent;
  msg.min_distance_mm = static_cast<std::uint16_t>(std::clamp<std::int32_t>(d.min_distance_mm, 0, 0xFFFF));
  msg.field_set = d.field_set;
  msg.config_checksum = config_checksum_.load();
  msg.track = d.track_id < 0 ? kNoTrack : static_cast<std::uint16_t>(d.track_id & 0xFFFF);
  if (!encode_command(msg)) return unexpected(LinkErrc::kBadContent);
  return msg;
}

Expected<void, OutputError> CanStopOutput::transmit(const SafetyCommandMsg& msg) noexcept {
  const auto payloads = encode_command(msg);
  if (!payloads) return unexpected(OutputError::kSendFailed);
  const std::uint8_t counter = counter_.fetch_add(1);
  const auto frames = build_group_frames(protocol_, Group::kCommand, *payloads, counter);
  for (const CanFrame& f : frames) {
    const auto sent = transport_.send(f);
    if (!sent) {
      // Stop at the first refusal: the arm sees an incomplete transmission (an error, hence STOP) rather than
      // a half-group that might pair with a later frame.
      last_io_error_ = sent.error();
      return unexpected(transport_.bus_state() == BusState::kBusOff ? OutputError::kBusOff : OutputError::kSendFailed);
    }
  }
  if (transport_.bus_state() == BusState::kBusOff) return unexpected(OutputError::kBusOff);
  return {};
}

Expected<void, OutputError> CanStopOutput::publish(const safety::Decision& decision) noexcept {
  const MonoTime now = clock_.now();
  auto msg = to_message(decision, now);
  bool invalid = false;
  if (!msg) {
    // A decision the protocol cannot carry (corrupted state, field set > 15, speed > 100): fail closed.
    invalid = true;
    SafetyCommandMsg fault;
    fault.command = safety::SafetyState::kFault;
    fault.cause = safety::Cause::kBadInput;
    fault.config_checksum = config_checksum_.load();
    msg = fault;
  }
  const auto result = transmit(*msg);
  sent_any_ = true;
  last_sent_ = *msg;
  last_sent_at_ = now;
  if (!result) return result;
  if (invalid) return unexpected(OutputError::kSendFailed);
  if (latched_stop_.load()) return unexpected(OutputError::kForcedStop);
  return {};
}

void CanStopOutput::force_stop() noexcept {
  latched_stop_.store(true);
  SafetyCommandMsg msg;
  msg.command = safety::SafetyState::kStop;
  msg.cause = safety::Cause::kInternalPanic;
  msg.config_checksum = config_checksum_.load();
  (void)transmit(msg);  // nothing more to do on failure: the arm's SCT stops it when the frames stop
}

bool CanStopOutput::due(const safety::Decision& decision, MonoTime now) const noexcept {
  if (!sent_any_ || now - last_sent_at_ >= protocol_.cycle) return true;
  const auto msg = to_message(decision, now);
  if (!msg) return true;
  return !(*msg == last_sent_);
}

}  // namespace safetyd::drivers::can
