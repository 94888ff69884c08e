#include <gtest/gtest.h>

#include <cstdint>
#include <limits>
#include <string>

#include "core/clock.hpp"
#include "core/expected.hpp"
#include "core/fixed_vector.hpp"
#include "core/panic.hpp"

namespace safetyd {
namespace {

enum class TestError { kBad, kWorse };

Expected<int, TestError> parse_positive(int v) {
  if (v < 0) return unexpected(TestError::kBad);
  return v;
}

TEST(Expected, HoldsValueOrError) {
  auto ok = parse_positive(3);
  ASSERT_TRUE(ok.has_value());
  EXPECT_EQ(*ok, 3);
  auto bad = parse_positive(-1);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error(), TestError::kBad);
  EXPECT_EQ(bad.value_or(7), 7);
}

TEST(Expected, MonadicChains) {
  auto doubled = parse_positive(4).transform([](int v) { return v * 2; });
  EXPECT_EQ(doubled.value(), 8);
  auto chained = parse_positive(-4).and_then([](int v) { return parse_positive(v - 10); });
  EXPECT_EQ(chained.error(), TestError::kBad);
}

TEST(Expected, VoidSpecialisation) {
  Expected<void, TestError> ok;
  EXPECT_TRUE(ok);
  Expected<void, TestError> bad = unexpected(TestError::kWorse);
  EXPECT_FALSE(bad);
  EXPECT_EQ(bad.error(), TestError::kWorse);
}

TEST(ExpectedDeathTest, WrongAccessPanics) {
  auto bad = parse_positive(-1);
  EXPECT_DEATH((void)bad.value(), "Expected::value\\(\\) called on an error");
  auto ok = parse_positive(1);
  EXPECT_DEATH((void)ok.error(), "Expected::error\\(\\) called on a value");
}

// The hook runs before the message: the outputs are stopped first.
TEST(PanicDeathTest, HooksRunBeforeAbort) {
  EXPECT_DEATH(
      {
        clear_panic_hooks_for_test();
        ASSERT_TRUE(register_panic_hook([]() noexcept { std::fputs("HOOK-STOP\n", stderr); }));
        panic("boom");
      },
      "HOOK-STOP\n(.|\n)*safetyd PANIC.*boom");
}

TEST(PanicDeathTest, EnforceIsAlwaysOn) {
  const int x = 1;
  EXPECT_DEATH(SAFETYD_ENFORCE(x == 2, "x must be two"), "x == 2: x must be two");
}

TEST(FixedVector, ReportsOverflowWithoutGrowing) {
  FixedVector<int, 2> v;
  EXPECT_TRUE(v.push_back(1));
  EXPECT_TRUE(v.push_back(2));
  EXPECT_FALSE(v.push_back(3));
  EXPECT_EQ(v.size(), 2u);
  EXPECT_EQ(v[1], 2);
  v.swap_remove(0);
  EXPECT_EQ(v.size(), 1u);
  EXPECT_EQ(v[0], 2);
}

TEST(FixedVectorDeathTest, OutOfRangePanics) {
  FixedVector<int, 2> v;
  EXPECT_DEATH((void)v[0], "index out of range");
}

TEST(Clock, FakeClockAdvancesOnlyWhenTold) {
  FakeClock clock(MonoTime::from_seconds(1.0));
  EXPECT_EQ(clock.now().ns, 1'000'000'000);
  clock.advance(std::chrono::milliseconds(20));
  EXPECT_EQ(clock.now().ns, 1'020'000'000);
  EXPECT_EQ((clock.now() - MonoTime::from_seconds(1.0)), std::chrono::milliseconds(20));
}

TEST(Clock, SteadyClockIsMonotonic) {
  SteadyClock clock;
  const MonoTime a = clock.now();
  const MonoTime b = clock.now();
  EXPECT_LE(a, b);
}

TEST(Clock, ArithmeticSaturatesInsteadOfOverflowing) {
  // The decision-log fuzzer found a replayed frame stamp near INT64_MIN: now - stamp overflowed (UB).
  constexpr std::int64_t kMax = std::numeric_limits<std::int64_t>::max();
  constexpr std::int64_t kMin = std::numeric_limits<std::int64_t>::min();
  const MonoTime now = MonoTime::from_ns(57'985'478'667'108'508);
  EXPECT_EQ((now - MonoTime::from_ns(kMin + 5)).count(), kMax);
  EXPECT_EQ((MonoTime::from_ns(kMin + 5) - now).count(), kMin);
  EXPECT_EQ((MonoTime::from_ns(kMax - 1) + std::chrono::seconds(1)).ns, kMax);
  EXPECT_EQ((MonoTime::from_ns(kMin + 1) - std::chrono::seconds(1)).ns, kMin);
  MonoTime t = MonoTime::from_ns(kMax - 3);
  t += std::chrono::nanoseconds(10);
  EXPECT_EQ(t.ns, kMax);
  // In range, nothing changes.
  EXPECT_EQ((MonoTime::from_ns(-5) - MonoTime::from_ns(7)).count(), -12);
  EXPECT_EQ((MonoTime::from_ns(-5) + std::chrono::nanoseconds(7)).ns, 2);
}

}  // namespace
}  // namespace safetyd
