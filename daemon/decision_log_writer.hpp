// The decision log's daemon side (daemon.decision_log_folder): the pipeline thread copies each step's record into a
// preallocated SPSC ring (no allocation, no I/O, never waits; a full ring drops the record and the next one that
// fits is preceded by a gap record, so a loss is visible in the log); a writer thread of its own encodes the records
// (safety/decision_log.hpp) and writes them to decisions-NNNNNN.sdl files of at most `file_bytes`, keeping the
// newest `keep_files`. Every file starts with the header, and every record holds the state before its step, so
// each file replays on its own.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "core/expected.hpp"
#include "daemon/spsc_ring.hpp"
#include "safety/decision_log.hpp"

namespace safetyd::daemon {

struct DecisionLogOptions {
  std::string folder;
  std::uint64_t file_bytes = 64ULL << 20;
  std::uint32_t keep_files = 8;
};

class DecisionLogWriter {
 public:
  // Creates the folder, starts the writer thread. The first file is the next unused index in the folder.
  [[nodiscard]] static Expected<std::unique_ptr<DecisionLogWriter>, std::string> open(
      const DecisionLogOptions& opt, const safety::DecisionLogHeader& header);
  DecisionLogWriter(const DecisionLogWriter&) = delete;
  DecisionLogWriter& operator=(const DecisionLogWriter&) = delete;
  // Writes everything still in the ring, then stops the thread.
  ~DecisionLogWriter();

  // Pipeline thread: one call per Monitor::step. Copies; never blocks.
  void offer(safety::StepKind kind, const safety::MonitorState& prev, const safety::MonitorInputs& in, MonoTime now,
             const safety::StepResult& out) noexcept;

  [[nodiscard]] std::uint64_t dropped() const noexcept { return dropped_.load(std::memory_order_relaxed); }
  [[nodiscard]] std::uint64_t written() const noexcept { return written_.load(std::memory_order_relaxed); }
  [[nodiscard]] std::uint64_t write_errors() const noexcept { return write_errors_.load(std::memory_order_relaxed); }
  // The file being written (writer thread's view; for tests and the status text after stop).
  [[nodiscard]] std::string current_file() const;

 private:
  static constexpr std::size_t kRing = 256;  // ~8.5 s at 30 pairs/s of writer stall before records drop
  DecisionLogWriter() = default;
  void run();
  bool open_next_file();
  void write_buffer();

  DecisionLogOptions opt_;
  std::vector<std::uint8_t> header_bytes_;
  std::unique_ptr<SpscRing<safety::StepRecord, kRing>> ring_;
  safety::StepRecord scratch_{};  // pipeline thread: the record being built
  std::uint64_t step_ = 0;        // pipeline thread
  std::uint64_t pending_gap_ = 0; // pipeline thread: records dropped since the last gap record went in
  std::atomic<std::uint64_t> dropped_{0};
  std::atomic<std::uint64_t> written_{0};
  std::atomic<std::uint64_t> write_errors_{0};
  std::atomic<bool> stop_{false};
  std::thread writer_;

  // Writer thread only.
  int fd_ = -1;
  std::uint64_t file_index_ = 0;
  std::uint64_t file_size_ = 0;
  std::vector<std::uint8_t> buf_;
  mutable std::atomic<std::uint64_t> current_index_{0};
};

}  // namespace safetyd::daemon
