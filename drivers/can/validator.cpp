#include "drivers/can/validator.hpp"

namespace safetyd::drivers::can {
namespace {

// SRVT is a property of the bus, so it is measured on the best clock both frames carry: the controller's
// hardware stamp, else the kernel's receive stamp, else the time the process read them.
[[nodiscard]] Duration pair_interval(const RxFrame& first, const RxFrame& second) noexcept {
  if (first.hardware_ns != 0 && second.hardware_ns != 0) return Duration{second.hardware_ns - first.hardware_ns};
  if (first.kernel_ns != 0 && second.kernel_ns != 0) return Duration{second.kernel_ns - first.kernel_ns};
  return second.rx_time - first.rx_time;
}

}  // namespace

GroupValidator::GroupValidator(const ProtocolConfig& config, Group group, MonoTime start, GroupCheck check,
                               const void* check_context) noexcept
    : config_(config),
      group_(group),
      members_(group_size(group)),
      check_(check),
      check_context_(check_context),
      start_(start) {}

std::uint32_t GroupValidator::total_errors() const noexcept {
  std::uint32_t sum = 0;
  for (std::size_t i = 1; i < kLinkErrcCount; ++i) sum += error_counts_[i];
  return sum;
}

void GroupValidator::fail(LinkErrc e) noexcept {
  last_error_ = e;
  ++error_counts_[static_cast<std::size_t>(e)];
  good_groups_ = 0;
  // The transmission being assembled can no longer complete; wait for the next one to start with member 0.
  next_member_ = 0;
  poisoned_ = true;
}

FeedOutcome GroupValidator::error_outcome(LinkErrc e, std::size_t member) noexcept {
  fail(e);
  return FeedOutcome{FeedKind::kError, e, member_message(group_, member)};
}

FeedOutcome GroupValidator::feed(const RxFrame& rx) noexcept {
  const IdMatch match = match_id(config_, rx.frame);
  if (!match.ours || group_of(match.message) != group_) return FeedOutcome{};
  const std::size_t member = member_index(match.message);
  if (rx.frame.rtr) {
    member_[member].pending = false;
    return error_outcome(LinkErrc::kBadFormat, member);
  }
  if (rx.frame.len != kClassicCanBytes) {
    member_[member].pending = false;
    return error_outcome(LinkErrc::kBadLength, member);
  }
  return match.inverted_copy ? on_inverted(member, rx) : on_normal(member, rx);
}

FeedOutcome GroupValidator::on_normal(std::size_t member, const RxFrame& rx) noexcept {
  MemberState& s = member_[member];
  const bool broken_pair = s.pending;
  // Keep the newest normal frame: if only the previous inverted copy was lost, this one may still pair.
  s.pending = true;
  s.normal = rx;
  if (broken_pair) return error_outcome(LinkErrc::kMissingInverted, member);
  return FeedOutcome{FeedKind::kAccepted, LinkErrc::kNone, member_message(group_, member)};
}

LinkErrc GroupValidator::classify_crc_failure(std::size_t member, const FrameBytes& bytes) const noexcept {
  const Message own = member_message(group_, member);
  for (std::size_t i = 0; i < kMessageCount; ++i) {
    const auto m = static_cast<Message>(i);
    if (m != own && e2e_crc_matches(bytes, data_id(config_, m))) return LinkErrc::kMasquerade;
  }
  for (const std::uint16_t id : config_.foreign_data_ids) {
    if (e2e_crc_matches(bytes, id)) return LinkErrc::kMasquerade;
  }
  return LinkErrc::kCrc;
}

FeedOutcome GroupValidator::on_inverted(std::size_t member, const RxFrame& rx) noexcept {
  MemberState& s = member_[member];
  if (!s.pending) return error_outcome(LinkErrc::kUnpairedInverted, member);
  s.pending = false;
  const Duration interval = pair_interval(s.normal, rx);
  if (interval < Duration::zero() || interval > config_.srvt) return error_outcome(LinkErrc::kSrvtExceeded, member);
  const FrameBytes& bytes = s.normal.frame.data;
  if (rx.frame.data != inverted(bytes)) return error_outcome(LinkErrc::kInvertedMismatch, member);
  const Message m = member_message(group_, member);
  if (!e2e_crc_matches(bytes, data_id(config_, m))) return error_outcome(classify_crc_failure(member, bytes), member);
  if (!content_ok(m, e2e_payload(bytes))) return error_outcome(LinkErrc::kBadContent, member);

  const std::uint8_t counter = e2e_counter(bytes);
  if (s.has_counter) {
    const auto delta = static_cast<std::uint8_t>(counter - s.last_counter);
    if (delta == 0) return error_outcome(LinkErrc::kRepeated, member);
    if (delta >= 128) return error_outcome(LinkErrc::kCounterBackwards, member);
    if (delta > 1) {
      // A valid frame after a gap: it is the new reference, but the gap itself is an error.
      s.last_counter = counter;
      return error_outcome(LinkErrc::kCounterJump, member);
    }
  }
  s.has_counter = true;
  s.last_counter = counter;
  return on_member_valid(member, bytes, rx);
}

FeedOutcome GroupValidator::on_member_valid(std::size_t member, const FrameBytes& bytes, const RxFrame& rx) noexcept {
  const Message m = member_message(group_, member);
  const std::uint8_t counter = e2e_counter(bytes);
  if (member == 0) {
    if (next_member_ != 0 && !poisoned_) {
      // The previous transmission never completed: one of its members was lost.
      fail(LinkErrc::kGroupIncomplete);
      poisoned_ = false;
      next_member_ = 1;
      assembling_counter_ = counter;
      assembling_[0] = e2e_payload(bytes);
      return FeedOutcome{FeedKind::kError, LinkErrc::kGroupIncomplete, m};
    }
    poisoned_ = false;
    next_member_ = 1;
    assembling_counter_ = counter;
    assembling_[0] = e2e_payload(bytes);
  } else {
    if (poisoned_) return FeedOutcome{FeedKind::kDiscarded, LinkErrc::kNone, m};
    if (member != next_member_ || counter != assembling_counter_) {
      return error_outcome(LinkErrc::kGroupIncomplete, member);
    }
    assembling_[member] = e2e_payload(bytes);
    ++next_member_;
  }
  if (next_member_ < members_) return FeedOutcome{FeedKind::kAccepted, LinkErrc::kNone, m};

  next_member_ = 0;
  if (check_ != nullptr) {
    const LinkErrc verdict = check_(assembling_, check_context_);
    if (verdict != LinkErrc::kNone) return error_outcome(verdict, member);
  }
  has_group_ = true;
  group_payloads_ = assembling_;
  group_counter_ = assembling_counter_;
  completing_frame_ = rx;
  last_complete_ = rx.rx_time;
  sct_expired_ = false;
  if (good_groups_ < config_.resync_groups) ++good_groups_;
  return FeedOutcome{FeedKind::kGroupComplete, LinkErrc::kNone, m};
}

LinkErrc GroupValidator::poll(MonoTime now) noexcept {
  LinkErrc first = LinkErrc::kNone;
  for (std::size_t i = 0; i < members_; ++i) {
    MemberState& s = member_[i];
    if (s.pending && now - s.normal.rx_time > config_.srvt) {
      s.pending = false;
      fail(LinkErrc::kSrvtExceeded);
      if (first == LinkErrc::kNone) first = LinkErrc::kSrvtExceeded;
    }
  }
  const MonoTime reference = has_group_ ? last_complete_ : start_;
  if (!sct_expired_ && now - reference > config_.sct) {
    sct_expired_ = true;
    fail(LinkErrc::kSctTimeout);
    // The stream is lost: its counters are no reference for what comes next. A restarted producer (safetyd or
    // the arm controller restarted) begins a new sequence anywhere; judged against the old counter, half of all
    // restarts would read "counter_backwards" for up to 128 transmissions. The next valid transmission starts a
    // new sequence, and the link is healthy again only after `resync_groups` consecutive valid groups of it
    // (a resynchronisation after loss of the connection, as PROFIsafe and E2E state machines do). While the
    // stream is alive, a repeated or backwards counter is still an error.
    for (MemberState& m : member_) m.has_counter = false;
    // A timeout is what changes the consumer's output; report it ahead of a simultaneous SRVT expiry.
    first = LinkErrc::kSctTimeout;
  }
  return first;
}

}  // namespace safetyd::drivers::can
