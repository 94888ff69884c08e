#include "daemon/output_stage.hpp"

#include "core/panic.hpp"

namespace safetyd::daemon {

safety::Decision select_command(const safety::Decision* newest, MonoTime now, Duration max_age) noexcept {
  safety::Decision stop;
  stop.state = safety::SafetyState::kStop;
  stop.speed_percent = 0;
  stop.made_at = now;
  if (newest == nullptr) {
    stop.cause = safety::Cause::kStartup;
    return stop;
  }
  const Duration age = now - newest->made_at;
  if (age > max_age || age < Duration{0}) {
    stop.cause = safety::Cause::kStaleDecision;
    stop.field_set = newest->field_set;
    return stop;
  }
  return *newest;
}

OutputStage::OutputStage(std::array<drivers::StopOutput*, kMaxOutputs> outputs, std::size_t count, Duration max_age)
    : outputs_(outputs), count_(count), max_age_(max_age) {
  SAFETYD_ENFORCE(count <= kMaxOutputs, "too many outputs");
  for (std::size_t i = 0; i < count_; ++i) SAFETYD_ENFORCE(outputs_[i] != nullptr, "null output");
}

OutputStage::CycleResult OutputStage::cycle(const safety::Decision* newest, MonoTime now) noexcept {
  CycleResult r;
  r.sent = select_command(newest, now, max_age_);
  if (output_fault_) {
    r.sent.state = safety::SafetyState::kFault;
    r.sent.cause = safety::Cause::kOutputFault;
    r.sent.speed_percent = 0;
  }
  for (std::size_t i = 0; i < count_; ++i) {
    auto res = outputs_[i]->publish(r.sent);
    if (!res) {
      r.all_ok = false;
      last_error_ = res.error();
      last_failed_ = i;
    }
  }
  if (!r.all_ok && !output_fault_) {
    // One channel failed: the others must not keep permitting motion on a decision that one channel missed.
    // FAULT goes out through publish(), the path a reset can release (clear_output_fault); force_stop() would hold
    // a healthy channel at STOP for good while the status reported RUN after the reset. A channel whose publish
    // fails stops by itself (GPIO de-energises, the arm's SCT runs out on a silent CAN bus).
    output_fault_ = true;
    r.sent.state = safety::SafetyState::kFault;
    r.sent.cause = safety::Cause::kOutputFault;
    r.sent.speed_percent = 0;
    for (std::size_t i = 0; i < count_; ++i) (void)outputs_[i]->publish(r.sent);
  }
  r.changed = !have_last_ || r.sent.state != last_sent_.state || r.sent.cause != last_sent_.cause;
  have_last_ = true;
  last_sent_ = r.sent;
  return r;
}

void OutputStage::stop_all(MonoTime now) noexcept {
  safety::Decision stop;
  stop.state = safety::SafetyState::kStop;
  stop.cause = safety::Cause::kShutdown;
  stop.made_at = now;
  for (std::size_t i = 0; i < count_; ++i) {
    (void)outputs_[i]->publish(stop);
    outputs_[i]->force_stop();
  }
  last_sent_ = stop;
  have_last_ = true;
}

const char* to_string(drivers::OutputError e) {
  switch (e) {
    case drivers::OutputError::kSendFailed: return "send failed";
    case drivers::OutputError::kReadBackMismatch: return "read-back mismatch";
    case drivers::OutputError::kChannelDiscrepancy: return "channel discrepancy";
    case drivers::OutputError::kNotOpen: return "not open";
    case drivers::OutputError::kBusOff: return "bus off";
    case drivers::OutputError::kForcedStop: return "forced to STOP (panic or shutdown)";
  }
  return "output error";
}

namespace {

std::array<std::atomic<drivers::StopOutput*>, 8> g_panic_outputs{};

void panic_hook() noexcept { force_stop_registered(); }

}  // namespace

bool register_for_panic_stop(drivers::StopOutput* out) noexcept {
  static const bool hooked = register_panic_hook(&panic_hook);
  if (!hooked) return false;
  for (auto& slot : g_panic_outputs) {
    drivers::StopOutput* expected = nullptr;
    if (slot.compare_exchange_strong(expected, out)) return true;
  }
  return false;
}

void unregister_all_for_panic_stop() noexcept {
  for (auto& slot : g_panic_outputs) slot.store(nullptr);
}

void force_stop_registered() noexcept {
  for (auto& slot : g_panic_outputs) {
    if (drivers::StopOutput* o = slot.load(); o != nullptr) o->force_stop();
  }
}

}  // namespace safetyd::daemon
