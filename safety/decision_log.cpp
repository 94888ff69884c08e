#include "safety/decision_log.hpp"

#include <bit>
#include <cinttypes>
#include <cstdio>
#include <cstring>
#include <map>
#include <type_traits>
#include <utility>

namespace safetyd::safety {
namespace {

constexpr char kMagic[8] = {'S', 'D', 'D', 'L', 'O', 'G', '\r', '\n'};

std::uint32_t fnv1a32(const std::uint8_t* p, std::size_t n) noexcept {
  std::uint32_t h = 2166136261U;
  for (std::size_t i = 0; i < n; ++i) {
    h ^= p[i];
    h *= 16777619U;
  }
  return h;
}

// Largest valid value of each enum stored in the log (a decoder refuses anything above).
constexpr unsigned enum_max(SafetyState) { return 3; }
constexpr unsigned enum_max(ArmState) { return 4; }
constexpr unsigned enum_max(ResetSource) { return 1; }
constexpr unsigned enum_max(StepKind) { return 2; }
constexpr unsigned enum_max(EventKind) { return 6; }
constexpr unsigned enum_max(ResetRefusal) { return 9; }
constexpr unsigned enum_max(Cause) { return 0xFFFF; }  // carried as is: the monitor decides what a cause means

// ---- archives: one description of every struct (visit below) serves the writer, the reader and the flattener.

class Writer {
 public:
  explicit Writer(std::vector<std::uint8_t>& out) : out_(out) {}
  template <class T>
  void f(const char* /*name*/, T& v) {
    if constexpr (std::is_same_v<T, bool>) {
      put<std::uint8_t>(v ? 1 : 0);
    } else if constexpr (std::is_enum_v<T>) {
      put(static_cast<std::underlying_type_t<T>>(v));
    } else if constexpr (std::is_same_v<T, double>) {
      put(std::bit_cast<std::uint64_t>(v));
    } else if constexpr (std::is_same_v<T, MonoTime>) {
      put<std::int64_t>(v.ns);
    } else if constexpr (std::is_same_v<T, Duration>) {
      put<std::int64_t>(v.count());
    } else {
      static_assert(std::is_integral_v<T>);
      put(v);
    }
  }
  template <class F>
  void scope(const char* /*name*/, int /*index*/, F&& fn) {
    fn();
  }
  // Element count of a fixed-capacity container.
  void count(const char* /*name*/, std::size_t& n, std::size_t /*max*/) { put(static_cast<std::uint32_t>(n)); }
  void mask(const char* name, FaultMask& m) {
    std::uint32_t b = m.bits();
    f(name, b);
  }
  template <class T>
  void put(T v) {
    const auto u = static_cast<std::uint64_t>(static_cast<std::make_unsigned_t<T>>(v));
    for (std::size_t i = 0; i < sizeof(T); ++i) out_.push_back(static_cast<std::uint8_t>(u >> (8 * i)));
  }

 private:
  std::vector<std::uint8_t>& out_;
};

class Reader {
 public:
  Reader(std::span<const std::uint8_t> b, std::size_t base) : b_(b), base_(base) {}
  template <class T>
  void f(const char* name, T& v) {
    if constexpr (std::is_same_v<T, bool>) {
      const auto x = get<std::uint8_t>(name);
      if (x > 1) fail(name, "is not a boolean (0 or 1)");
      v = x == 1;
    } else if constexpr (std::is_enum_v<T>) {
      using U = std::underlying_type_t<T>;
      const U x = get<U>(name);
      if (static_cast<unsigned>(x) > enum_max(T{})) fail(name, "is not a known value");
      v = static_cast<T>(x);
    } else if constexpr (std::is_same_v<T, double>) {
      v = std::bit_cast<double>(get<std::uint64_t>(name));
    } else if constexpr (std::is_same_v<T, MonoTime>) {
      v = MonoTime::from_ns(get<std::int64_t>(name));
    } else if constexpr (std::is_same_v<T, Duration>) {
      v = Duration(get<std::int64_t>(name));
    } else {
      v = get<T>(name);
    }
  }
  template <class F>
  void scope(const char* /*name*/, int /*index*/, F&& fn) {
    if (!failed()) fn();
  }
  void count(const char* name, std::size_t& n, std::size_t max) {
    const auto c = get<std::uint32_t>(name);
    if (c > max) {
      fail(name, "count exceeds the fixed capacity");
      n = 0;
      return;
    }
    n = c;
  }
  void mask(const char* name, FaultMask& m) {
    const auto b = get<std::uint32_t>(name);
    constexpr unsigned kBits = FaultMask::kLast - FaultMask::kFirst + 1;
    if ((b >> kBits) != 0) fail(name, "has bits outside the fault codes");
    m.clear();
    for (unsigned i = 0; i < kBits; ++i)
      if ((b & (1U << i)) != 0) m.set(static_cast<Cause>(FaultMask::kFirst + i));
  }
  template <class T>
  T get(const char* name) {
    if (failed()) return T{};
    if (b_.size() - pos_ < sizeof(T)) {
      fail(name, "runs past the end of the record");
      return T{};
    }
    std::uint64_t u = 0;
    for (std::size_t i = 0; i < sizeof(T); ++i) u |= static_cast<std::uint64_t>(b_[pos_ + i]) << (8 * i);
    pos_ += sizeof(T);
    return static_cast<T>(static_cast<std::make_unsigned_t<T>>(u));
  }
  void fail(const char* name, const char* what) {
    if (failed()) return;
    error_offset_ = base_ + pos_;
    error_ = std::string("field ") + name + " " + what;
  }
  [[nodiscard]] bool failed() const { return !error_.empty(); }
  [[nodiscard]] const std::string& error() const { return error_; }
  [[nodiscard]] std::size_t error_offset() const { return error_offset_; }
  [[nodiscard]] std::size_t pos() const { return pos_; }

 private:
  std::span<const std::uint8_t> b_;
  std::size_t base_;
  std::size_t pos_ = 0;
  std::string error_;
  std::size_t error_offset_ = 0;
};

class Flattener {
 public:
  std::vector<std::pair<std::string, std::string>> items;
  template <class T>
  void f(const char* name, T& v) {
    char buf[48];
    if constexpr (std::is_same_v<T, bool>) {
      std::snprintf(buf, sizeof buf, "%s", v ? "true" : "false");
    } else if constexpr (std::is_same_v<T, SafetyState>) {
      std::snprintf(buf, sizeof buf, "%s", to_string(v));
    } else if constexpr (std::is_same_v<T, Cause>) {
      std::snprintf(buf, sizeof buf, "0x%04x", static_cast<unsigned>(v));
    } else if constexpr (std::is_enum_v<T>) {
      std::snprintf(buf, sizeof buf, "%u", static_cast<unsigned>(v));
    } else if constexpr (std::is_same_v<T, double>) {
      std::snprintf(buf, sizeof buf, "%.17g", v);
    } else if constexpr (std::is_same_v<T, MonoTime>) {
      std::snprintf(buf, sizeof buf, "%" PRId64 " ns", v.ns);
    } else if constexpr (std::is_same_v<T, Duration>) {
      std::snprintf(buf, sizeof buf, "%" PRId64 " ns", static_cast<std::int64_t>(v.count()));
    } else if constexpr (std::is_signed_v<T>) {
      std::snprintf(buf, sizeof buf, "%" PRId64, static_cast<std::int64_t>(v));
    } else {
      std::snprintf(buf, sizeof buf, "%" PRIu64, static_cast<std::uint64_t>(v));
    }
    items.emplace_back(prefix_ + name, buf);
  }
  template <class F>
  void scope(const char* name, int index, F&& fn) {
    const std::size_t keep = prefix_.size();
    prefix_ += name;
    if (index >= 0) prefix_ += "[" + std::to_string(index) + "]";
    prefix_ += ".";
    fn();
    prefix_.resize(keep);
  }
  void count(const char* name, std::size_t& n, std::size_t /*max*/) {
    std::uint64_t c = n;
    f(name, c);
  }
  void mask(const char* name, FaultMask& m) {
    std::uint32_t b = m.bits();
    char buf[16];
    std::snprintf(buf, sizeof buf, "0x%05x", b);
    items.emplace_back(prefix_ + name, buf);
  }

 private:
  std::string prefix_;
};

template <class A, class T, std::size_t N, class F>
void visit_vector(A& a, const char* name, FixedVector<T, N>& v, F&& each) {
  std::size_t n = v.size();
  a.count((std::string(name) + ".size").c_str(), n, N);
  if constexpr (std::is_same_v<A, Reader>) {
    v.clear();
    for (std::size_t i = 0; i < n; ++i) (void)v.push_back(T{});
  }
  for (std::size_t i = 0; i < n && i < v.size(); ++i) a.scope(name, static_cast<int>(i), [&] { each(v[i]); });
}

// ---- the structs, field by field, in declaration order.

template <class A>
void visit(A& a, FieldSet& s) {
  a.f("speed_level", s.speed_level);
  a.f("protective_m", s.protective_m);
  a.f("warning_m", s.warning_m);
  a.f("slow_speed_percent", s.slow_speed_percent);
  a.scope("region", -1, [&] {
    visit_vector(a, "floor", s.region.floor, [&](Polygon& poly) {
      visit_vector(a, "vertex", poly, [&](Point2& p) {
        a.f("x", p.x);
        a.f("y", p.y);
      });
    });
    a.f("z_min", s.region.z_min);
    a.f("z_max", s.region.z_max);
  });
}

template <class A>
void visit(A& a, MonitorConfig& c) {
  a.scope("zones", -1, [&] {
    visit_vector(a, "sets", c.zones.sets, [&](FieldSet& s) { visit(a, s); });
    a.f("hysteresis_m", c.zones.hysteresis_m);
    a.f("speed_level_confirm_time", c.zones.speed_level_confirm_time);
  });
  a.scope("separation", -1, [&] {
    auto& s = c.separation;
    a.f("frame_period", s.times.frame_period);
    a.f("processing_deadline", s.times.processing_deadline);
    a.f("output_cycle", s.times.output_cycle);
    a.f("arm_reaction", s.times.arm_reaction);
    a.f("max_stereo_skew", s.times.max_stereo_skew);
    a.f("human_speed_m_s", s.human_speed_m_s);
    a.f("detection_capability_mm", s.detection_capability_mm);
    a.f("person_uncertainty_m", s.person_uncertainty_m);
    a.f("robot_uncertainty_m", s.robot_uncertainty_m);
    a.f("speed_level_count", s.speed_level_count);
    for (std::size_t i = 0; i < s.levels.size(); ++i) {
      a.scope("levels", static_cast<int>(i), [&] {
        a.f("robot_speed_m_s", s.levels[i].robot_speed_m_s);
        a.f("stop_time_s", s.levels[i].stop_time_s);
        a.f("stop_distance_m", s.levels[i].stop_distance_m);
      });
    }
  });
  a.scope("diagnostics", -1, [&] {
    auto& d = c.diagnostics;
    a.f("frame_timeout", d.frame_timeout);
    a.f("max_evidence_age", d.max_evidence_age);
    a.f("rebuild_limit", d.rebuild_limit);
    a.f("min_mean_luma", d.image.min_mean_luma);
    a.f("max_mean_luma", d.image.max_mean_luma);
    a.f("min_contrast", d.image.min_contrast);
    a.f("max_bright_fraction", d.image.max_bright_fraction);
    a.f("max_dark_fraction", d.image.max_dark_fraction);
    a.f("frozen_identical_frames", d.frozen_identical_frames);
    a.f("expected_config_checksum", d.expected_config_checksum);
    a.f("expected_calibration_checksum", d.expected_calibration_checksum);
    a.f("arm_status_timeout", d.arm_status_timeout);
    a.f("arm_stop_confirm_time", d.arm_stop_confirm_time);
    a.f("arm_slow_confirm_time", d.arm_slow_confirm_time);
    a.f("startup_grace", d.startup_grace);
  });
  a.scope("restart", -1, [&] {
    auto& r = c.restart;
    a.f("automatic_restart", r.automatic_restart);
    a.f("automatic_restart_clear_time", r.automatic_restart_clear_time);
    a.f("minimum_stop_time", r.minimum_stop_time);
    a.f("reset_press_min", r.reset_press_min);
    a.f("reset_press_max", r.reset_press_max);
    a.f("software_reset_allowed", r.software_reset_allowed);
  });
  a.f("rebuild_reaction", c.rebuild_reaction);
}

template <class A>
void visit(A& a, MonitorState& s) {
  a.f("initialized", s.initialized);
  a.f("started_at", s.started_at);
  a.f("last_step", s.last_step);
  a.f("armed", s.armed);
  a.f("output", s.output);
  a.f("cause", s.cause);
  a.f("stop_since", s.stop_since);
  a.f("slow_since", s.slow_since);
  a.mask("latched", s.latched);
  a.f("latched_cause", s.latched_cause);
  a.f("second_channel", s.second_channel);
  a.f("interlock", s.interlock);
  a.f("clear_timing", s.clear_timing);
  a.f("clear_since", s.clear_since);
  a.f("protective_occupied", s.protective_occupied);
  a.f("warning_occupied", s.warning_occupied);
  a.scope("fields", -1, [&] {
    a.f("active", s.fields.active);
    a.f("pending", s.fields.pending);
    a.f("pending_since", s.fields.pending_since);
  });
  for (std::size_t i = 0; i < kCameraCount; ++i) {
    a.scope("diagnostics.cameras", static_cast<int>(i), [&] {
      auto& t = s.diagnostics.cameras[i];
      a.f("seen", t.seen);
      a.f("last_sequence", t.last_sequence);
      a.f("last_captured_at", t.last_captured_at);
      a.f("last_signature", t.last_signature);
      a.f("last_signature_valid", t.last_signature_valid);
      a.f("identical_count", t.identical_count);
    });
  }
  a.f("last_reset_id", s.last_reset_id);
}

template <class A>
void visit(A& a, MonitorInputs& in) {
  for (std::size_t i = 0; i < kCameraCount; ++i) {
    a.scope("cameras", static_cast<int>(i), [&] {
      auto& c = in.cameras[i];
      a.f("present", c.present);
      a.f("sequence", c.sequence);
      a.f("captured_at", c.captured_at);
      a.f("processed_ok", c.processed_ok);
      a.f("health_ok", c.health_ok);
      a.f("mean_luma", c.health.mean_luma);
      a.f("contrast", c.health.contrast);
      a.f("bright_fraction", c.health.bright_fraction);
      a.f("dark_fraction", c.health.dark_fraction);
      a.f("signature", c.health.signature);
      a.f("samples", c.health.samples);
    });
  }
  a.f("evidence_valid", in.evidence_valid);
  a.f("pair_captured_at0", in.pair_captured_at[0]);
  a.f("pair_captured_at1", in.pair_captured_at[1]);
  a.f("stereo_skew", in.stereo_skew);
  visit_vector(a, "persons", in.persons, [&](PersonInput& p) {
    a.f("track_id", p.track_id);
    a.f("distance_lo_m", p.distance_lo_m);
    a.f("distance_hi_m", p.distance_hi_m);
    a.f("cameras", p.cameras);
    a.f("has_position", p.has_position);
    a.f("min_x", p.position.min_x);
    a.f("min_y", p.position.min_y);
    a.f("min_z", p.position.min_z);
    a.f("max_x", p.position.max_x);
    a.f("max_y", p.position.max_y);
    a.f("max_z", p.position.max_z);
  });
  a.f("persons_overflow", in.persons_overflow);
  a.f("background_rebuild", in.background_rebuild);
  a.f("rebuild_duration", in.rebuild_duration);
  a.f("deadline_met", in.deadline_met);
  a.f("config_checksum", in.config_checksum);
  a.f("calibration_checksum", in.calibration_checksum);
  a.f("arm_status_present", in.arm_status_present);
  a.scope("arm", -1, [&] {
    a.f("state", in.arm.state);
    a.f("speed_level", in.arm.speed_level);
    a.f("stop_acknowledged", in.arm.stop_acknowledged);
    a.f("slow_acknowledged", in.arm.slow_acknowledged);
    for (std::size_t j = 0; j < kArmJoints; ++j)
      a.scope("joint_rad", static_cast<int>(j), [&] { a.f("value", in.arm.joint_rad[j]); });
    a.f("received_at", in.arm.received_at);
  });
  a.scope("reset", -1, [&] {
    a.f("id", in.reset.id);
    a.f("source", in.reset.source);
    a.f("press_duration", in.reset.press_duration);
  });
  a.f("internal_fault", in.internal_fault);
  a.f("output_fault", in.output_fault);
}

template <class A>
void visit(A& a, StepOutcome& o) {
  a.scope("decision", -1, [&] {
    auto& d = o.decision;
    a.f("state", d.state);
    a.f("speed_percent", d.speed_percent);
    a.f("min_distance_mm", d.min_distance_mm);
    a.f("cause", d.cause);
    a.f("field_set", d.field_set);
    a.f("track_id", d.track_id);
    a.f("made_at", d.made_at);
  });
  a.f("second_channel_stop", o.second_channel_stop);
  a.f("active_faults", o.active_faults);
  a.f("latched_faults", o.latched_faults);
  a.scope("reset", -1, [&] {
    a.f("handled", o.reset.handled);
    a.f("accepted", o.reset.accepted);
    a.f("refusal", o.reset.refusal);
  });
  visit_vector(a, "events", o.events, [&](Event& e) {
    a.f("at", e.at);
    a.f("kind", e.kind);
    a.f("from", e.from);
    a.f("to", e.to);
    a.f("cause", e.cause);
    a.f("track_id", e.track_id);
    a.f("distance_mm", e.distance_mm);
    a.f("field_set", e.field_set);
    a.f("detail", e.detail);
  });
  a.f("events_dropped", o.events_dropped);
}

template <class A>
void visit(A& a, StepRecord& r) {
  a.f("step", r.step);
  a.f("kind", r.kind);
  if (r.kind == StepKind::kGap) {
    a.f("dropped", r.dropped);
    return;
  }
  a.f("now", r.now);
  a.scope("prev", -1, [&] { visit(a, r.prev); });
  a.scope("in", -1, [&] { visit(a, r.in); });
  a.scope("out", -1, [&] { visit(a, r.out); });
}

template <class A>
void visit(A& a, DecisionLogHeader& h) {
  a.f("config_checksum", h.config_checksum);
  a.f("calibration_checksum", h.calibration_checksum);
  a.scope("monitor", -1, [&] { visit(a, h.monitor); });
}

// Length-prefixed, checked frame around one encoded object.
template <class T>
void encode_framed(const T& obj, std::vector<std::uint8_t>& out) {
  const std::size_t start = out.size();
  Writer w(out);
  w.put<std::uint32_t>(0);  // length, patched below
  T copy = obj;             // the archives take references; encoding never changes the object
  visit(w, copy);
  const std::size_t len = out.size() - start - 4;
  for (std::size_t i = 0; i < 4; ++i) out[start + i] = static_cast<std::uint8_t>((len >> (8 * i)) & 0xFFU);
  w.put<std::uint32_t>(fnv1a32(out.data() + start + 4, len));
}

template <class T>
std::vector<std::uint8_t> bytes_of(const T& obj) {
  std::vector<std::uint8_t> out;
  Writer w(out);
  T copy = obj;
  visit(w, copy);
  return out;
}

template <class T>
std::vector<FieldDifference> compare(const T& recorded, const T& replayed) {
  std::vector<FieldDifference> diffs;
  if (bytes_of(recorded) == bytes_of(replayed)) return diffs;
  Flattener fr, fp;
  T a = recorded, b = replayed;
  visit(fr, a);
  visit(fp, b);
  std::map<std::string, std::pair<std::string, std::string>> both;
  for (auto& [k, v] : fr.items) both[k].first = v;
  for (auto& [k, v] : fp.items) both[k].second = v;
  // Keep declaration order for the fields both have; a field only one side has (an extra event) reads "(absent)".
  for (auto& [k, v] : fr.items) {
    auto& p = both[k];
    if (p.first != p.second) diffs.push_back({k, p.first, p.second.empty() ? "(absent)" : p.second});
  }
  for (auto& [k, v] : fp.items) {
    bool in_recorded = false;
    for (auto& [k2, v2] : fr.items)
      if (k2 == k) in_recorded = true;
    if (!in_recorded) diffs.push_back({k, "(absent)", v});
  }
  return diffs;
}

}  // namespace

StepOutcome outcome_of(const StepResult& r) noexcept {
  StepOutcome o;
  o.decision = r.decision;
  o.second_channel_stop = r.second_channel_stop;
  o.active_faults = r.active_faults.bits();
  o.latched_faults = r.latched_faults.bits();
  o.reset = r.reset;
  o.events = r.events;
  o.events_dropped = r.events_dropped;
  return o;
}

void encode_header(const DecisionLogHeader& h, std::vector<std::uint8_t>& out) {
  out.insert(out.end(), std::begin(kMagic), std::end(kMagic));
  Writer w(out);
  w.put<std::uint32_t>(kDecisionLogVersion);
  encode_framed(h, out);
}

void encode_record(const StepRecord& r, std::vector<std::uint8_t>& out) { encode_framed(r, out); }

Expected<DecodedLog, DecisionLogError> decode_log(std::span<const std::uint8_t> bytes) {
  DecodedLog log;
  auto err = [](std::size_t off, std::string msg) { return unexpected(DecisionLogError{off, std::move(msg)}); };
  if (bytes.size() < sizeof kMagic + 4 || std::memcmp(bytes.data(), kMagic, sizeof kMagic) != 0) {
    return err(0, "not a safetyd decision log (magic \"SDDLOG\" missing)");
  }
  std::size_t pos = sizeof kMagic;
  auto u32_at = [&](std::size_t p) {
    std::uint32_t v = 0;
    for (std::size_t i = 0; i < 4; ++i) v |= static_cast<std::uint32_t>(bytes[p + i]) << (8 * i);
    return v;
  };
  const std::uint32_t version = u32_at(pos);
  if (version != kDecisionLogVersion) {
    return err(pos, "decision log version " + std::to_string(version) + ", this build reads version " +
                        std::to_string(kDecisionLogVersion));
  }
  pos += 4;
  // Returns the payload of the frame at `pos`, or an error naming `what`.
  auto frame = [&](const std::string& what) -> Expected<std::span<const std::uint8_t>, DecisionLogError> {
    if (bytes.size() - pos < 4) return err(pos, what + ": truncated (the length is cut off)");
    const std::uint32_t len = u32_at(pos);
    if (len > kDecisionLogMaxRecord) {
      return err(pos, what + ": length " + std::to_string(len) + " exceeds the limit " +
                          std::to_string(kDecisionLogMaxRecord) + " (corrupt)");
    }
    if (bytes.size() - pos - 4 < static_cast<std::size_t>(len) + 4) {
      return err(pos, what + ": truncated (" + std::to_string(len) + " bytes declared, " +
                          std::to_string(bytes.size() - pos - 4) + " left in the file)");
    }
    auto payload = bytes.subspan(pos + 4, len);
    const std::uint32_t check = u32_at(pos + 4 + len);
    if (check != fnv1a32(payload.data(), payload.size())) return err(pos, what + ": check mismatch (corrupt)");
    pos += 4 + static_cast<std::size_t>(len) + 4;
    return payload;
  };
  auto decode_into = [&](auto& obj, std::span<const std::uint8_t> payload, std::size_t base,
                         const std::string& what) -> Expected<void, DecisionLogError> {
    Reader r(payload, base);
    visit(r, obj);
    if (r.failed()) return err(r.error_offset(), what + ": " + r.error());
    if (r.pos() != payload.size()) {
      return err(base + r.pos(), what + ": " + std::to_string(payload.size() - r.pos()) + " unexpected trailing bytes");
    }
    return {};
  };
  {
    const std::size_t base = pos + 4;
    auto h = frame("header");
    if (!h) return unexpected(h.error());
    if (auto d = decode_into(log.header, *h, base, "header"); !d) return unexpected(d.error());
  }
  while (pos < bytes.size()) {
    const std::string what = "record " + std::to_string(log.records.size());
    const std::size_t base = pos + 4;
    auto p = frame(what);
    if (!p) return unexpected(p.error());
    StepRecord rec;  // visit() reads the kind before the fields that depend on it
    if (auto d = decode_into(rec, *p, base, what); !d) return unexpected(d.error());
    log.records.push_back(std::move(rec));
  }
  return log;
}

std::vector<FieldDifference> compare_outcomes(const StepOutcome& recorded, const StepOutcome& replayed) {
  return compare(recorded, replayed);
}

std::vector<FieldDifference> compare_states(const MonitorState& recorded, const MonitorState& replayed) {
  return compare(recorded, replayed);
}

ReplayReport replay_log(const Monitor& monitor, const DecodedLog& log) {
  ReplayReport rep;
  rep.records = log.records.size();
  bool have = false;
  MonitorState chained{};
  for (std::size_t i = 0; i < log.records.size(); ++i) {
    const StepRecord& r = log.records[i];
    if (r.kind == StepKind::kGap) {
      ++rep.gaps;
      rep.dropped += r.dropped;
      have = false;
      continue;
    }
    if (have) {
      for (auto& d : compare_states(r.prev, chained)) {
        rep.differences.push_back({r.step, i, {"prev." + d.field, d.recorded, d.replayed}});
      }
    }
    if (auto ok = monitor.check_state(r.prev); !ok) {
      // Not this monitor's state (a corrupt or foreign log): report it, do not step on it.
      rep.differences.push_back({r.step, i, {"prev", ok.error().message, "not replayable"}});
      ++rep.rejected;
      have = false;
      continue;
    }
    const StepResult res = monitor.step(r.prev, r.in, r.now);
    ++rep.steps;
    for (auto& d : compare_outcomes(r.out, outcome_of(res))) {
      rep.differences.push_back({r.step, i, {"out." + d.field, d.recorded, d.replayed}});
    }
    chained = res.state;
    have = true;
  }
  return rep;
}

}  // namespace safetyd::safety
