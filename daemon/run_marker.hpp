// The run marker of the crash-latched restart (issue 8, docs/safety.md "Crash-latched restart"): a small file in the
// unit's RuntimeDirectory, created when the daemon starts and removed only by a clean shutdown. A start that finds
// it knows the previous run was killed, crashed or aborted, and hands StartCondition::kAfterAbnormalEnd to the
// monitor (safety/ only sees that flag; all file handling is here). Start-up and exit only, never per frame.
#pragma once

#include <string>

#include "core/expected.hpp"

namespace safetyd::daemon {

// Whether `path` existed, then (re)writes it with this process's pid. An error (the folder is missing or not
// writable) means a crash could not be latched: the caller refuses to start.
[[nodiscard]] Expected<bool, std::string> begin_run(const std::string& path);

// Removes the marker after a clean shutdown. A marker that is already gone is not an error.
[[nodiscard]] Expected<void, std::string> end_run_cleanly(const std::string& path);

}  // namespace safetyd::daemon
