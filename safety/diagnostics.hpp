// Diagnostics: every check that can put the monitor into FAULT, evaluated once per step from the inputs and a
// little per-camera history. A check that trips reports its Cause in the step that sees the condition (so FAULT
// follows within one cycle); the monitor latches it.
//
// Two kinds of "missing" are told apart. Before the first complete evidence since start (and within the start-up
// grace time) a missing or stale input only keeps the monitor in STOP (Cause::kStartup): cameras, chain and arm are
// still coming up. After that, or once the grace time is over, missing or stale is a fault. Everything else
// (frozen, covered, skew, checksum, bad input, arm fault, EDM, internal, output) is a fault from the first step.
#pragma once

#include <array>
#include <cstdint>

#include "core/clock.hpp"
#include "safety/decision.hpp"
#include "safety/monitor_inputs.hpp"
#include "safety/separation.hpp"

namespace safetyd::safety {

// One bit per fault cause 0x1001 + i.
class FaultMask {
 public:
  static constexpr std::uint16_t kFirst = 0x1001;
  static constexpr std::uint16_t kLast = 0x1011;

  [[nodiscard]] static constexpr bool is_fault(Cause c) noexcept {
    const auto v = static_cast<std::uint16_t>(c);
    return v >= kFirst && v <= kLast;
  }
  constexpr void set(Cause c) noexcept {
    if (is_fault(c)) bits_ |= bit(c);
  }
  [[nodiscard]] constexpr bool test(Cause c) const noexcept { return is_fault(c) && (bits_ & bit(c)) != 0; }
  [[nodiscard]] constexpr bool any() const noexcept { return bits_ != 0; }
  [[nodiscard]] constexpr std::uint32_t bits() const noexcept { return bits_; }
  constexpr void clear() noexcept { bits_ = 0; }
  constexpr FaultMask& operator|=(FaultMask o) noexcept {
    bits_ |= o.bits_;
    return *this;
  }
  // Faults in this mask that are not in `o`.
  [[nodiscard]] constexpr FaultMask without(FaultMask o) const noexcept {
    FaultMask m;
    m.bits_ = bits_ & ~o.bits_;
    return m;
  }
  // The fault with the lowest code (the reported one when several trip at once).
  [[nodiscard]] constexpr Cause first() const noexcept {
    for (std::uint16_t v = kFirst; v <= kLast; ++v)
      if ((bits_ & (1U << (v - kFirst))) != 0) return static_cast<Cause>(v);
    return Cause::kNone;
  }
  constexpr bool operator==(const FaultMask&) const = default;

 private:
  [[nodiscard]] static constexpr std::uint32_t bit(Cause c) noexcept {
    return 1U << (static_cast<std::uint16_t>(c) - kFirst);
  }
  std::uint32_t bits_ = 0;
};

// Human-readable message for any cause (faults and normal causes), for the journal and safetyctl.
[[nodiscard]] const char* cause_message(Cause c) noexcept;

struct ImageLimits {
  double min_mean_luma = 12.0;       // below: covered lens or lights off
  double max_mean_luma = 240.0;      // above: blinded
  double min_contrast = 4.0;         // luma standard deviation below this: covered / defocused / blank image
  double max_bright_fraction = 0.40; // more clipped-bright pixels than this: blinded (sun, lamp in the lens)
  double max_dark_fraction = 0.90;   // more clipped-dark pixels than this: covered
};

struct DiagnosticsConfig {
  Duration frame_timeout = std::chrono::microseconds(66'667);   // two frame periods at 30 fps
  Duration max_evidence_age = std::chrono::milliseconds(90);    // chain result age limit
  Duration rebuild_limit = std::chrono::seconds(2);             // background rebuild beyond this: fault
  ImageLimits image{};
  std::uint32_t frozen_identical_frames = 1;  // consecutive frames with an identical signature that mean frozen
  std::uint32_t expected_config_checksum = 0;
  std::uint32_t expected_calibration_checksum = 0;
  Duration arm_status_timeout = std::chrono::milliseconds(50);
  Duration arm_stop_confirm_time = std::chrono::milliseconds(60);  // the arm's declared time to acknowledge STOP
  Duration arm_slow_confirm_time = std::chrono::milliseconds(60);  // ... and SLOW
  Duration startup_grace = std::chrono::seconds(10);
};

struct CameraTrack {
  bool seen = false;
  std::uint64_t last_sequence = 0;
  MonoTime last_captured_at{};
  std::uint64_t last_signature = 0;
  bool last_signature_valid = false;
  std::uint32_t identical_count = 0;
};

struct DiagnosticsState {
  std::array<CameraTrack, kCameraCount> cameras{};
};

// What the monitor tells the diagnostics about itself.
struct DiagnosticsContext {
  bool armed = false;          // complete evidence has been seen since start
  MonoTime started_at{};       // the first step
  SafetyState commanded = SafetyState::kStop;  // the output of the previous step
  MonoTime stop_since{};       // when the output last became STOP or FAULT
  MonoTime slow_since{};       // when the output last became SLOW
};

struct DiagnosticsResult {
  DiagnosticsState next{};
  FaultMask active{};          // faults present in this step
  bool incomplete = false;     // evidence missing or stale without being a fault (start-up)
  bool rebuild_slow = false;   // a rebuild is running within its limit
  bool second_channel = false; // EDM: STOP not confirmed by the arm in time
};

[[nodiscard]] Expected<void, ValidationError> validate_diagnostics_config(const DiagnosticsConfig& cfg,
                                                                          const ResponseTimes& times);

[[nodiscard]] DiagnosticsResult evaluate_diagnostics(const DiagnosticsConfig& cfg, const ResponseTimes& times,
                                                     const DiagnosticsState& prev, const MonitorInputs& in,
                                                     const DiagnosticsContext& ctx, MonoTime now) noexcept;

}  // namespace safetyd::safety
