// Builds the pipeline and the output channels that a configuration asks for, from the parts this build has.
// What is not built in is refused with a message (fail closed), never replaced by a stand-in that would produce
// results: a daemon that cannot perceive says so and keeps the arm stopped.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "config/daemon_config.hpp"
#include "core/clock.hpp"
#include "daemon/pipeline.hpp"
#include "drivers/can/transport.hpp"
#include "drivers/gpio/gpio_stop_output.hpp"
#include "drivers/stop_output.hpp"
#include "safety/monitor.hpp"

namespace safetyd::daemon {

// `arm_link`: the CAN transport the outputs opened (arm status comes back on it), or null. Without it, a simulated
// source stands in for the arm controller (SimArmFeed, said so in describe()), and any other source has no arm
// status at all, so the monitor keeps the arm stopped. `start`: how the previous run ended (the run marker).
[[nodiscard]] Expected<std::unique_ptr<Pipeline>, std::string> make_pipeline(
    const config::DaemonConfig& cfg, const MonotonicClock& clock, drivers::can::CanTransport* arm_link = nullptr,
    safety::StartCondition start = safety::StartCondition::kClean);

struct BuiltOutputs {
  std::vector<std::shared_ptr<void>> devices;  // transports and line sets the outputs use; destroyed after them
  std::vector<std::unique_ptr<drivers::StopOutput>> owned;
  class StdoutSink* stdout_sink = nullptr;       // in `owned` when present
  drivers::gpio::GpioStopOutput* gpio = nullptr;  // in `owned` when present (its reset button input)
  drivers::can::CanTransport* can = nullptr;      // in `devices` when present (arm status is received on it)
  std::string description;
};
// Opens every enabled channel (SocketCAN, libgpiod, stdout). `max_decision_age`: each channel also refuses to
// execute an older decision (a second freshness check behind the output cycle's own).
[[nodiscard]] Expected<BuiltOutputs, std::string> make_outputs(const config::DaemonConfig& cfg,
                                                               const MonotonicClock& clock);

// The CAN frames carry 32 bits of the config checksum: the two halves of the FNV-1a-64 value XORed.
[[nodiscard]] constexpr std::uint32_t checksum32(std::uint64_t c) noexcept {
  return static_cast<std::uint32_t>(c ^ (c >> 32));
}

// Frame-rate estimate from successive arrival times (exponential average over about 10 frames).
class FpsMeter {
 public:
  void add(MonoTime t) noexcept;
  [[nodiscard]] double fps() const noexcept { return fps_; }

 private:
  MonoTime last_{};
  bool have_ = false;
  double fps_ = 0.0;
};

}  // namespace safetyd::daemon
