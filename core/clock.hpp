// Time as a value. vision/ and safety/ never read a clock: the caller passes `now`.
// The daemon owns the one real clock; tests use FakeClock.
#pragma once

#include <chrono>
#include <cstdint>
#include <limits>

namespace safetyd {

using Duration = std::chrono::nanoseconds;

// A monotonic instant in nanoseconds since an arbitrary epoch (CLOCK_MONOTONIC on the robot).
struct MonoTime {
  std::int64_t ns = 0;

  [[nodiscard]] static constexpr MonoTime from_ns(std::int64_t n) { return MonoTime{n}; }
  [[nodiscard]] static constexpr MonoTime from_seconds(double s) {
    return MonoTime{static_cast<std::int64_t>(s * 1e9)};
  }
  [[nodiscard]] constexpr double seconds() const { return static_cast<double>(ns) * 1e-9; }
  constexpr auto operator<=>(const MonoTime&) const = default;
  // Arithmetic saturates at the int64 limits instead of overflowing: a garbage timestamp from a driver or a
  // replayed log must give a huge age (stale, so STOP), never undefined behaviour.
  constexpr MonoTime operator+(Duration d) const { return MonoTime{sat_add(ns, d.count())}; }
  constexpr MonoTime operator-(Duration d) const { return MonoTime{sat_sub(ns, d.count())}; }
  constexpr Duration operator-(MonoTime o) const { return Duration{sat_sub(ns, o.ns)}; }
  constexpr MonoTime& operator+=(Duration d) {
    ns = sat_add(ns, d.count());
    return *this;
  }

  [[nodiscard]] static constexpr std::int64_t sat_add(std::int64_t a, std::int64_t b) {
    std::int64_t r = 0;
    if (__builtin_add_overflow(a, b, &r)) return b > 0 ? kMax : kMin;
    return r;
  }
  [[nodiscard]] static constexpr std::int64_t sat_sub(std::int64_t a, std::int64_t b) {
    std::int64_t r = 0;
    if (__builtin_sub_overflow(a, b, &r)) return b < 0 ? kMax : kMin;
    return r;
  }
  static constexpr std::int64_t kMax = std::numeric_limits<std::int64_t>::max();
  static constexpr std::int64_t kMin = std::numeric_limits<std::int64_t>::min();
};

class MonotonicClock {
 public:
  virtual ~MonotonicClock() = default;
  [[nodiscard]] virtual MonoTime now() const noexcept = 0;
};

// std::chrono::steady_clock is CLOCK_MONOTONIC on Linux.
class SteadyClock final : public MonotonicClock {
 public:
  [[nodiscard]] MonoTime now() const noexcept override {
    return MonoTime{std::chrono::duration_cast<Duration>(std::chrono::steady_clock::now().time_since_epoch())
                        .count()};
  }
};

class FakeClock final : public MonotonicClock {
 public:
  explicit FakeClock(MonoTime start = {}) : now_(start) {}
  [[nodiscard]] MonoTime now() const noexcept override { return now_; }
  void advance(Duration d) { now_ += d; }
  void set(MonoTime t) { now_ = t; }

 private:
  MonoTime now_;
};

}  // namespace safetyd
