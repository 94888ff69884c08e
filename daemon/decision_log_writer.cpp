#include "daemon/decision_log_writer.hpp"
#include "daemon/realtime.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <filesystem>

namespace safetyd::daemon {
namespace {

std::string file_name(const std::string& folder, std::uint64_t index) {
  char b[32];
  std::snprintf(b, sizeof b, "decisions-%06llu.sdl", static_cast<unsigned long long>(index));
  return folder + "/" + b;
}

}  // namespace

Expected<std::unique_ptr<DecisionLogWriter>, std::string> DecisionLogWriter::open(
    const DecisionLogOptions& opt, const safety::DecisionLogHeader& header) {
  std::unique_ptr<DecisionLogWriter> w(new DecisionLogWriter());
  std::error_code ec;
  std::filesystem::create_directories(opt.folder, ec);
  if (ec) return unexpected("decision log folder " + opt.folder + ": " + ec.message());
  w->opt_ = opt;
  safety::encode_header(header, w->header_bytes_);
  w->ring_ = std::make_unique<SpscRing<safety::StepRecord, kRing>>();
  // Continue after the highest index present, so a restart never overwrites an earlier run's log.
  std::uint64_t next = 0;
  for (const auto& e : std::filesystem::directory_iterator(opt.folder, ec)) {
    unsigned long long n = 0;
    if (std::sscanf(e.path().filename().c_str(), "decisions-%llu.sdl", &n) == 1) next = std::max<std::uint64_t>(next, n + 1);
  }
  w->file_index_ = next;
  if (!w->open_next_file()) return unexpected("decision log " + file_name(opt.folder, next) + ": cannot create");
  w->buf_.reserve(256 * 1024);
  DecisionLogWriter* self = w.get();
  w->writer_ = std::thread([self] { self->run(); });
  set_thread_name(w->writer_, "sd-decisionlog");
  return w;
}

DecisionLogWriter::~DecisionLogWriter() {
  stop_.store(true, std::memory_order_release);
  if (writer_.joinable()) writer_.join();
  if (fd_ >= 0) ::close(fd_);
}

std::string DecisionLogWriter::current_file() const { return file_name(opt_.folder, current_index_.load()); }

void DecisionLogWriter::offer(safety::StepKind kind, const safety::MonitorState& prev, const safety::MonitorInputs& in,
                              MonoTime now, const safety::StepResult& out) noexcept {
  const std::uint64_t step = step_++;
  if (pending_gap_ > 0) {
    scratch_.step = step;
    scratch_.kind = safety::StepKind::kGap;
    scratch_.dropped = pending_gap_;
    if (!ring_->try_push(scratch_)) {
      ++pending_gap_;
      dropped_.fetch_add(1, std::memory_order_relaxed);
      return;
    }
    pending_gap_ = 0;
  }
  scratch_.step = step;
  scratch_.kind = kind;
  scratch_.now = now;
  scratch_.prev = prev;
  scratch_.in = in;
  scratch_.out = safety::outcome_of(out);
  scratch_.dropped = 0;
  if (!ring_->try_push(scratch_)) {
    ++pending_gap_;
    dropped_.fetch_add(1, std::memory_order_relaxed);
  }
}

bool DecisionLogWriter::open_next_file() {
  if (fd_ >= 0) ::close(fd_);
  const std::string path = file_name(opt_.folder, file_index_);
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) return false;
  current_index_.store(file_index_);
  if (file_index_ >= opt_.keep_files) {
    std::error_code ec;
    std::filesystem::remove(file_name(opt_.folder, file_index_ - opt_.keep_files), ec);  // absent is fine
  }
  ++file_index_;
  file_size_ = 0;
  buf_.assign(header_bytes_.begin(), header_bytes_.end());
  write_buffer();
  return true;
}

void DecisionLogWriter::write_buffer() {
  std::size_t off = 0;
  while (fd_ >= 0 && off < buf_.size()) {
    const ssize_t n = ::write(fd_, buf_.data() + off, buf_.size() - off);
    if (n < 0) {
      if (errno == EINTR) continue;
      write_errors_.fetch_add(1, std::memory_order_relaxed);
      break;
    }
    off += static_cast<std::size_t>(n);
  }
  file_size_ += off;
  buf_.clear();
}

void DecisionLogWriter::run() {
  safety::StepRecord rec;
  std::vector<std::uint8_t> one;
  one.reserve(16 * 1024);
  for (;;) {
    const bool stopping = stop_.load(std::memory_order_acquire);
    bool any = false;
    while (ring_->try_pop(rec)) {
      any = true;
      one.clear();
      safety::encode_record(rec, one);
      if (file_size_ + buf_.size() + one.size() > opt_.file_bytes && file_size_ + buf_.size() > header_bytes_.size()) {
        write_buffer();
        if (!open_next_file()) {
          write_errors_.fetch_add(1, std::memory_order_relaxed);
          continue;  // the record is lost (counted); the next rotation tries again
        }
      }
      buf_.insert(buf_.end(), one.begin(), one.end());
      written_.fetch_add(1, std::memory_order_relaxed);
      if (buf_.size() >= 128 * 1024) write_buffer();
    }
    if (!buf_.empty()) write_buffer();
    if (stopping) break;
    if (!any) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

}  // namespace safetyd::daemon
