#include "drivers/gpio/gpio_stop_output.hpp"

namespace safetyd::drivers::gpio {

GpioStopOutput::GpioStopOutput(GpioLines& lines, const DualChannelTiming& timing, const MonotonicClock& clock,
                               Duration max_decision_age) noexcept
    : lines_(lines),
      clock_(clock),
      max_decision_age_(max_decision_age),
      logic_(timing, lines.has_full_speed_feedback(), clock.now()) {}

Expected<void, OutputError> GpioStopOutput::fail_driver(MonoTime now) noexcept {
  lines_.de_energise_all();
  logic_.driver_error(now);
  fault_.store(GpioFault::kDriver);
  return unexpected(OutputError::kSendFailed);
}

Expected<void, OutputError> GpioStopOutput::publish(const safety::Decision& decision) noexcept {
  const MonoTime now = clock_.now();
  safety::SafetyState requested = decision.state;
  if (latched_stop_.load() || (max_decision_age_ > Duration::zero() && now - decision.made_at > max_decision_age_)) {
    requested = safety::most_severe(requested, safety::SafetyState::kStop);
  }

  const auto inputs = lines_.read_inputs();
  if (!inputs) return fail_driver(now);

  const GpioFault before = logic_.fault();
  DualChannelResult r = logic_.step(now, requested, *inputs);
  reset_stuck_.store(r.reset_stuck);
  if (r.reset_event) {
    // The same press that releases the monitor's restart interlock clears a latched channel fault, but only
    // once everything reads back as stopped; otherwise the fault stays and the monitor stays in FAULT.
    if (before != GpioFault::kNone && !r.new_fault && logic_.try_clear_fault(*inputs)) r.fault = GpioFault::kNone;
    reset_pending_.store(true);
  }
  if (latched_stop_.load()) r.outputs = kAllDeEnergised;

  const auto set = lines_.set_outputs(r.outputs);
  if (!set) return fail_driver(now);

  fault_.store(r.fault);
  if (r.fault != GpioFault::kNone) return unexpected(to_output_error(r.fault));
  if (latched_stop_.load()) return unexpected(OutputError::kForcedStop);
  return {};
}

void GpioStopOutput::force_stop() noexcept {
  latched_stop_.store(true);
  lines_.de_energise_all();
}

}  // namespace safetyd::drivers::gpio
