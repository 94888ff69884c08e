// The decision log: per monitor step, everything Monitor::step consumed (the state before, MonitorInputs, now) and
// what it produced, in a compact versioned binary format, so that `safety-eval replay` can re-run the monitor
// offline and compare decisions bit for bit. Pure format code: encode into / decode from a byte buffer; no file
// I/O, no clock (the daemon's writer thread owns the file, daemon/decision_log_writer.hpp).
//
// File layout (little-endian, every number fixed width, doubles as their IEEE-754 bit pattern):
//   "SDDLOG\r\n"  u32 version  u32 header_length  header  u32 header_check
//   header:       u64 config_checksum  u32 calibration_checksum  MonitorConfig (every field, declaration order)
//   records:      u32 payload_length  payload  u32 check           (check: FNV-1a-32 over the payload)
//   payload:      u64 step  u8 kind  i64 now_ns  MonitorState prev  MonitorInputs in  StepOutcome out
//                 kind kGap: u64 step, u8 kind, u64 dropped (records the writer could not take: the chain breaks)
// Each record carries the state before the step, so a stretch of the log replays from any record (after a gap, a
// rotated file, a tampered record) and a chained replay checks that the recorded state follows.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "core/clock.hpp"
#include "core/expected.hpp"
#include "safety/monitor.hpp"

namespace safetyd::safety {

inline constexpr std::uint32_t kDecisionLogVersion = 1;
inline constexpr std::size_t kDecisionLogMaxRecord = 64 * 1024;  // a record is ~3 kB; larger is corruption

enum class StepKind : std::uint8_t {
  kFrame = 0,  // a pipeline step (a stereo pair or a camera timeout)
  kReset = 1,  // a reset request handled on the newest inputs
  kGap = 2,    // records lost between the frame path and the writer (ring full)
};

// What a step produced, as compared on replay.
struct StepOutcome {
  Decision decision;
  bool second_channel_stop = false;
  std::uint32_t active_faults = 0;   // FaultMask bits
  std::uint32_t latched_faults = 0;
  ResetOutcome reset{};
  FixedVector<Event, kMaxEventsPerStep> events;
  std::uint32_t events_dropped = 0;
};
[[nodiscard]] StepOutcome outcome_of(const StepResult& r) noexcept;

struct StepRecord {
  std::uint64_t step = 0;
  StepKind kind = StepKind::kFrame;
  MonoTime now{};
  MonitorState prev{};
  MonitorInputs in{};
  StepOutcome out{};
  std::uint64_t dropped = 0;  // kGap only
};

struct DecisionLogHeader {
  std::uint64_t config_checksum = 0;       // the daemon config's FNV-1a-64
  std::uint32_t calibration_checksum = 0;  // the rig's checksum
  MonitorConfig monitor{};
};

// Encoders append to `out` (the caller reuses the buffer: no allocation once it has grown).
void encode_header(const DecisionLogHeader& h, std::vector<std::uint8_t>& out);
void encode_record(const StepRecord& r, std::vector<std::uint8_t>& out);

struct DecisionLogError {
  std::size_t offset = 0;  // byte offset in the log where the problem is
  std::string message;     // says what is wrong, with the record number where there is one
};

struct DecodedLog {
  DecisionLogHeader header;
  std::vector<StepRecord> records;
};
// Refuses (with the byte offset) a wrong magic or version, a length beyond the data or kDecisionLogMaxRecord, a
// failed check, a field value outside its type (bool other than 0/1, unknown enum value, too many persons/events),
// and trailing bytes after a record. A log cut off mid-record is an error naming the record.
[[nodiscard]] Expected<DecodedLog, DecisionLogError> decode_log(std::span<const std::uint8_t> bytes);

// Field-by-field comparison for replay reports: "decision.state", "events[2].cause", "prev.fields.active" ...
struct FieldDifference {
  std::string field;
  std::string recorded;
  std::string replayed;
};
[[nodiscard]] std::vector<FieldDifference> compare_outcomes(const StepOutcome& recorded, const StepOutcome& replayed);
[[nodiscard]] std::vector<FieldDifference> compare_states(const MonitorState& recorded, const MonitorState& replayed);

// Re-runs `monitor` over the records and reports every difference. Chained: each step starts from the state the
// previous replayed step produced (the first from its recorded state); where the recorded state differs, that is
// reported and the replay continues from the recorded one, so one bad record does not hide the rest. After a gap
// the replay restarts from the next record's state.
struct ReplayDifference {
  std::uint64_t step = 0;
  std::size_t record = 0;
  FieldDifference diff;
};
struct ReplayReport {
  std::size_t records = 0;
  std::size_t steps = 0;
  std::size_t gaps = 0;
  std::size_t rejected = 0;  // records whose recorded state this monitor cannot have produced (not stepped)
  std::uint64_t dropped = 0;
  std::vector<ReplayDifference> differences;
};
[[nodiscard]] ReplayReport replay_log(const Monitor& monitor, const DecodedLog& log);

}  // namespace safetyd::safety
