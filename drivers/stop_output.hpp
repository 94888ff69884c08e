// The narrow interface every output channel implements (CAN, GPIO, stdout sink).
#pragma once

#include "core/expected.hpp"
#include "safety/decision.hpp"

namespace safetyd::drivers {

// kForcedStop: the channel was driven to STOP by force_stop() (panic, shutdown) and stays there until the process
// ends; a publish reports it so that such a channel is never counted as healthy.
enum class OutputError { kSendFailed, kReadBackMismatch, kChannelDiscrepancy, kNotOpen, kBusOff, kForcedStop };

class StopOutput {
 public:
  virtual ~StopOutput() = default;
  // Called every output cycle and at once on a change. Must not block or allocate.
  [[nodiscard]] virtual Expected<void, OutputError> publish(const safety::Decision& decision) noexcept = 0;
  // Drives the channel to STOP by the most direct means available and keeps it there for good (every later publish
  // sends STOP and reports kForcedStop); used by the panic hook and on shutdown only. A channel fault that a reset
  // may clear goes through publish() (FAULT), never through this.
  virtual void force_stop() noexcept = 0;
};

}  // namespace safetyd::drivers
