#include "daemon/realtime.hpp"

#include <pthread.h>
#include <sched.h>
#include <signal.h>
#include <sys/mman.h>
#include <sys/signalfd.h>

#include <cerrno>
#include <cstring>

namespace safetyd::daemon {

Expected<void, std::string> lock_memory() {
  if (::mlockall(MCL_CURRENT | MCL_FUTURE) != 0) {
    return unexpected(std::string("mlockall failed: ") + std::strerror(errno) +
                      " (raise LimitMEMLOCK= or set daemon.mlockall = false)");
  }
  return {};
}

Expected<void, std::string> set_fifo_priority(int priority) { return set_fifo_priority(::pthread_self(), priority); }

Expected<void, std::string> set_fifo_priority(std::thread::native_handle_type thread, int priority) {
  sched_param p{};
  p.sched_priority = priority;
  const int rc = ::pthread_setschedparam(thread, SCHED_FIFO, &p);
  if (rc != 0) {
    return unexpected("SCHED_FIFO priority " + std::to_string(priority) + " refused: " + std::strerror(rc) +
                      " (raise LimitRTPRIO= or set daemon.sched_fifo_priority = 0)");
  }
  return {};
}

Expected<void, std::string> set_cpu_affinity(const std::vector<int>& cpus) {
  if (cpus.empty()) return unexpected(std::string("empty CPU list"));
  cpu_set_t set;
  CPU_ZERO(&set);
  for (int c : cpus) {
    if (c < 0 || c >= CPU_SETSIZE) return unexpected("CPU " + std::to_string(c) + " out of range");
    CPU_SET(static_cast<std::size_t>(c), &set);
  }
  const int rc = ::pthread_setaffinity_np(::pthread_self(), sizeof set, &set);
  if (rc != 0) return unexpected(std::string("CPU affinity refused: ") + std::strerror(rc));
  return {};
}

void set_thread_name(std::thread::native_handle_type thread, const char* name) noexcept {
  (void)::pthread_setname_np(thread, name);
}

Expected<int, std::string> block_signals_to_fd() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGHUP);
  if (const int rc = ::pthread_sigmask(SIG_BLOCK, &set, nullptr); rc != 0) {
    return unexpected(std::string("pthread_sigmask: ") + std::strerror(rc));
  }
  const int fd = ::signalfd(-1, &set, SFD_NONBLOCK | SFD_CLOEXEC);
  if (fd < 0) return unexpected(std::string("signalfd: ") + std::strerror(errno));
  return fd;
}

}  // namespace safetyd::daemon
