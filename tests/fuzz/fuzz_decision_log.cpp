// libFuzzer harness: the decision log reader (safety/decision_log.hpp), which `safety-eval replay` runs on files
// from outside. Input: one mode byte, then the log bytes. Mode odd: the harness first rewrites every frame's
// FNV-1a-32 check (the format's own rule) so the mutations reach the field decoder instead of stopping at the
// check. Properties: an accepted log re-encodes to exactly the input (every field has one encoding: bools 0/1,
// enums in range, counts within capacity); a refused one has a message and an offset inside the input; a log
// whose monitor configuration validates replays without crashing, reporting what it reports.
#include <cstddef>
#include <cstdint>
#include <vector>

#include "safety/decision_log.hpp"
#include "tests/fuzz/fuzz_support.hpp"

namespace safety = safetyd::safety;

namespace {

std::uint32_t fnv1a32(const std::uint8_t* p, std::size_t n) {
  std::uint32_t h = 2166136261U;
  for (std::size_t i = 0; i < n; ++i) {
    h ^= p[i];
    h *= 16777619U;
  }
  return h;
}

std::uint32_t u32_at(const std::vector<std::uint8_t>& b, std::size_t p) {
  return static_cast<std::uint32_t>(b[p]) | (static_cast<std::uint32_t>(b[p + 1]) << 8) |
         (static_cast<std::uint32_t>(b[p + 2]) << 16) | (static_cast<std::uint32_t>(b[p + 3]) << 24);
}

void fix_checks(std::vector<std::uint8_t>& b) {
  std::size_t pos = 12;  // magic + version
  while (b.size() >= pos + 8) {
    const std::uint32_t len = u32_at(b, pos);
    if (len > safety::kDecisionLogMaxRecord || b.size() - pos - 4 < static_cast<std::size_t>(len) + 4) return;
    const std::uint32_t c = fnv1a32(b.data() + pos + 4, len);
    for (std::size_t i = 0; i < 4; ++i) b[pos + 4 + len + i] = static_cast<std::uint8_t>(c >> (8 * i));
    pos += 8 + len;
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1 || size > 256 * 1024) return 0;
  std::vector<std::uint8_t> bytes(data + 1, data + size);
  if ((data[0] & 1U) != 0) fix_checks(bytes);
  auto log = safety::decode_log(bytes);
  if (!log) {
    FUZZ_CHECK(!log.error().message.empty());
    FUZZ_CHECK(log.error().offset <= bytes.size());
    return 0;
  }
  std::vector<std::uint8_t> again;
  safety::encode_header(log->header, again);
  for (const auto& r : log->records) safety::encode_record(r, again);
  FUZZ_CHECK(again == bytes);
  auto mon = safety::Monitor::create(log->header.monitor);
  if (mon) {
    const safety::ReplayReport rep = safety::replay_log(*mon, *log);
    FUZZ_CHECK(rep.records == log->records.size());
    FUZZ_CHECK(rep.steps + rep.gaps + rep.rejected == rep.records);
    for (const auto& d : rep.differences) FUZZ_CHECK(!d.diff.field.empty());
  }
  return 0;
}
