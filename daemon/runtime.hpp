// The daemon's threads and how they meet (docs/architecture.md, "Threads and time"):
//
//   pipeline thread  Pipeline::step() in a loop -> decision ring -> ...
//   output thread    timerfd at the output cycle: newest decision (or STOP when stale) -> every StopOutput
//   service thread   (the caller of run()) poll over signalfd, a tick timerfd and the control socket:
//                    events -> journal, status line, STATUS=, READY=1, WATCHDOG=1, SIGTERM/SIGHUP, safetyctl
//
// They share only fixed-capacity SPSC rings and atomics; the first two never allocate, log or block on the
// service thread. WATCHDOG=1 is sent only while every stage's heartbeat advances (WatchdogGate).
#pragma once

#include <atomic>
#include <cstdio>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include "core/clock.hpp"
#include "daemon/control_server.hpp"
#include "daemon/events.hpp"
#include "daemon/heartbeat.hpp"
#include "daemon/journal.hpp"
#include "daemon/notifier.hpp"
#include "daemon/output_stage.hpp"
#include "daemon/pipeline.hpp"
#include "daemon/spsc_ring.hpp"

namespace safetyd::daemon {

struct RuntimeOptions {
  Duration output_cycle{std::chrono::milliseconds(20)};
  Duration decision_max_age{std::chrono::milliseconds(83)};
  Duration status_period{std::chrono::seconds(1)};
  Duration service_tick{std::chrono::milliseconds(20)};
  Duration stall_limit{std::chrono::milliseconds(500)};  // a stage idle this long starves the watchdog
  Duration run_for{0};                                   // 0: until a signal or stop request
  int signal_fd = -1;                                    // from block_signals_to_fd(); -1: none
  std::string socket_path;                               // empty: no control socket
  std::string reset_group;
  std::uint64_t config_checksum = 0;
  std::FILE* status_out = nullptr;  // one status line per status_period; nullptr: none
  int fifo_priority = 0;            // pipeline and output threads (output one level higher)
  std::vector<int> cpus;            // affinity of the pipeline and output threads
  std::vector<int> output_cpus;     // the output thread's affinity instead, when not empty
  // SIGHUP: validates the new config completely. OK: run() returns kReload and the caller rebuilds everything.
  std::function<Expected<void, std::string>()> validate_reload;
  std::function<void()> on_tick;  // service thread, every tick (e.g. StdoutSink::flush)
  // Service thread, every tick: true when the reset button gave a valid press (a reset request without a client).
  std::function<bool()> poll_reset_input;
};

enum class ExitReason { kSignal, kReload, kSourceEnded, kTimeUp, kFatal, kRequested };
[[nodiscard]] const char* to_string(ExitReason r);

struct RunResult {
  ExitReason reason = ExitReason::kRequested;
  std::string message;
  bool reset_accepted = false;  // a reset was accepted during this run (releases the crash latch, run_marker.hpp)
  bool fault_at_exit = false;   // the last decision was FAULT (a latched fault not yet reset)
};

class Runtime {
 public:
  Runtime(Pipeline& pipeline, std::array<drivers::StopOutput*, kMaxOutputs> outputs, std::size_t output_count,
          Notifier& notifier, LogSink& log, const MonotonicClock& clock, RuntimeOptions options);
  Runtime(const Runtime&) = delete;
  Runtime& operator=(const Runtime&) = delete;
  ~Runtime();

  // Runs the service loop on the calling thread until a stop; every output is at STOP when it returns.
  RunResult run();
  // Thread-safe.
  void request_stop() noexcept { stop_requested_.store(true, std::memory_order_release); }

  // Observers (thread-safe), for tests and the status command.
  [[nodiscard]] bool ready_sent() const noexcept { return ready_flag_.load(std::memory_order_acquire); }
  [[nodiscard]] std::uint64_t events_dropped() const noexcept;
  [[nodiscard]] std::uint64_t output_overruns() const noexcept { return overruns_.load(std::memory_order_relaxed); }
  [[nodiscard]] const Heartbeats& heartbeats() const noexcept { return beats_; }

 private:
  struct ResetRequest {
    std::uint32_t token = 0;
  };
  void pipeline_main();
  void output_main();
  void drain_events(MonoTime now);
  void record(const Event& e);
  void status_line(MonoTime now);
  [[nodiscard]] std::string status_text() const;
  [[nodiscard]] std::string events_text(int count) const;
  [[nodiscard]] std::string lateness_text() const;

  Pipeline& pipeline_;
  std::array<drivers::StopOutput*, kMaxOutputs> outputs_;
  std::size_t output_count_;
  Notifier& notifier_;
  LogSink& log_;
  const MonotonicClock& clock_;
  RuntimeOptions opt_;
  OutputStage stage_;

  Heartbeats beats_;
  ReadyGate ready_;
  std::atomic<bool> ready_flag_{false};
  std::atomic<bool> stop_threads_{false};
  std::atomic<bool> stop_requested_{false};
  std::atomic<bool> pipeline_exited_{false};
  std::atomic<int> pipeline_end_{-1};  // PipelineErrc that ended the pipeline thread, -1: running
  std::atomic<bool> clear_output_fault_{false};
  std::atomic<bool> reset_accepted_{false};
  std::atomic<int> rt_failed_{0};      // 1: pipeline thread, 2: output thread could not get its RT settings
  std::atomic<std::uint64_t> overruns_{0};
  // Output cycle lateness: wake-up time minus the timer's scheduled expiry, 50 us bins (the last one collects
  // everything from 100 ms), written by the output thread, read by status_text (docs/reliability.md, soak).
  static constexpr std::size_t kLatenessBins = 2001;
  static constexpr std::int64_t kLatenessBinNs = 50'000;
  std::array<std::atomic<std::uint64_t>, kLatenessBins> lateness_{};
  std::atomic<std::int64_t> lateness_max_ns_{0};
  std::atomic<std::uint64_t> step_events_dropped_{0};  // beyond a step's event capacity

  SpscRing<safety::Decision, 64> decisions_;      // pipeline -> output
  SpscRing<Event, 256> pipeline_events_;          // pipeline -> service
  SpscRing<Event, 256> output_events_;            // output -> service
  SpscRing<ResetRequest, 8> resets_;              // service -> pipeline

  // Latest values for status (written by one thread each, read by the service thread).
  struct Shared {
    std::atomic<std::uint8_t> decided_state{static_cast<std::uint8_t>(safety::SafetyState::kStop)};
    std::atomic<std::uint16_t> decided_cause{static_cast<std::uint16_t>(safety::Cause::kStartup)};
    std::atomic<std::int32_t> min_distance_mm{0};
    std::atomic<std::int32_t> field_set{0};
    std::atomic<std::int32_t> people{0};
    std::atomic<std::int64_t> latency_ns{0};
    std::atomic<std::uint64_t> pairs{0};
    std::atomic<std::uint64_t> step_errors{0};
    std::array<std::atomic<double>, 2> fps{};
    std::array<std::atomic<bool>, 2> camera_healthy{};
    std::atomic<std::uint8_t> sent_state{static_cast<std::uint8_t>(safety::SafetyState::kStop)};
    std::atomic<std::uint16_t> sent_cause{static_cast<std::uint16_t>(safety::Cause::kStartup)};
  } shared_;

  // Service-thread state.
  ControlServer control_;
  std::array<Event, 64> history_{};
  std::size_t history_count_ = 0;
  std::size_t history_next_ = 0;
  std::uint32_t next_reset_token_ = 1;
  std::optional<std::uint32_t> pending_reset_;
  MonoTime started_{};
  std::string wiring_;
  std::string last_status_text_;

  std::thread pipeline_thread_;
  std::thread output_thread_;
};

}  // namespace safetyd::daemon
