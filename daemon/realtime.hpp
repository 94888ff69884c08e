// Optional real-time settings. Each one either takes effect or returns the system's refusal as text: the daemon
// then exits with that message instead of running with timing it did not get.
#pragma once

#include <string>
#include <thread>
#include <vector>

#include "core/expected.hpp"

namespace safetyd::daemon {

// mlockall(MCL_CURRENT | MCL_FUTURE): no page faults on the frame path after start-up.
[[nodiscard]] Expected<void, std::string> lock_memory();
// SCHED_FIFO at `priority` (1..99) for the calling thread, or for `thread`.
[[nodiscard]] Expected<void, std::string> set_fifo_priority(int priority);
[[nodiscard]] Expected<void, std::string> set_fifo_priority(std::thread::native_handle_type thread, int priority);
// Pins the calling thread to `cpus` (must be non-empty).
[[nodiscard]] Expected<void, std::string> set_cpu_affinity(const std::vector<int>& cpus);

// Names a thread for top -H, perf and /proc/PID/task/*/comm (at most 15 characters). Diagnostic only: a refusal
// is ignored.
void set_thread_name(std::thread::native_handle_type thread, const char* name) noexcept;
inline void set_thread_name(std::thread& thread, const char* name) noexcept {
  set_thread_name(thread.native_handle(), name);
}

// Blocks SIGTERM, SIGINT and SIGHUP in the calling thread (do it before any thread starts, so that every thread
// inherits the mask) and returns a signalfd that reports them.
[[nodiscard]] Expected<int, std::string> block_signals_to_fd();

}  // namespace safetyd::daemon
