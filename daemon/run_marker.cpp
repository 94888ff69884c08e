#include "daemon/run_marker.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>

namespace safetyd::daemon {
namespace {

std::string errno_text(const std::string& what) { return what + ": " + std::strerror(errno); }

}  // namespace

Expected<bool, std::string> begin_run(const std::string& path) {
  struct stat st {};
  bool existed = false;
  if (::lstat(path.c_str(), &st) == 0) {
    existed = true;
  } else if (errno != ENOENT) {
    return unexpected(errno_text("run marker " + path));
  }
  // O_NOFOLLOW: the folder is the daemon's own, but a planted symlink must not make it write elsewhere.
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_NOFOLLOW | O_CLOEXEC, 0600);
  if (fd < 0) return unexpected(errno_text("cannot write the run marker " + path));
  char text[48];
  const int n = std::snprintf(text, sizeof text, "pid %ld\n", static_cast<long>(::getpid()));
  const bool wrote = n > 0 && ::write(fd, text, static_cast<std::size_t>(n)) == static_cast<ssize_t>(n);
  const int write_errno = errno;
  ::close(fd);
  if (!wrote) {
    errno = write_errno;
    return unexpected(errno_text("cannot write the run marker " + path));
  }
  return existed;
}

Expected<void, std::string> end_run_cleanly(const std::string& path) {
  if (::unlink(path.c_str()) != 0 && errno != ENOENT) return unexpected(errno_text("cannot remove the run marker " + path));
  return {};
}

}  // namespace safetyd::daemon
