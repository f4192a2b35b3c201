// The words and bounds of screening, defined once: verdicts, mark labels, bag sources and statuses with their
// spellings, and the limits of a decision, a lease and a listing's page. The wire (PROTOCOL.md section 6), the store
// (screening/, which keeps these spellings in its tables) and the OpenAPI document all read them here. Header only,
// no JSON.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace unveil::protocol {

enum class ScreeningVerdict { kClear, kSuspect };
enum class MarkLabel { kKnife, kGun, kIed, kLiquid, kOther };
enum class BagSource { kInbox, kUpload };
// queued: waiting at its level; assigned: leased to one screener; decided: final verdict given; rejected: the loader
// could not read it (never retried).
enum class BagStatus { kQueued, kAssigned, kDecided, kRejected };
// A screener's answer to a scanner's alarm (a threat object of its Threat Detection Report).
enum class AlarmAnswer { kConfirmed, kRejected };
// What a screener did with a candidate the tour showed (bag.candidate, PROTOCOL.md 6.4).
enum class CandidateOutcome { kMarked, kSkipped };

// The spellings, indexed by the enumerations' values; the store's tables hold the same words
// (screening/migrations.cpp).
inline constexpr std::array<std::string_view, 2> kVerdictNames{"clear", "suspect"};
// IED: improvised explosive device.
inline constexpr std::array<std::string_view, 5> kMarkLabelNames{"knife", "gun", "ied", "liquid", "other"};
inline constexpr std::array<std::string_view, 2> kBagSourceNames{"inbox", "upload"};
inline constexpr std::array<std::string_view, 4> kBagStatusNames{"queued", "assigned", "decided", "rejected"};
inline constexpr std::array<std::string_view, 2> kAlarmAnswerNames{"confirmed", "rejected"};
inline constexpr std::array<std::string_view, 2> kCandidateOutcomeNames{"marked", "skipped"};

// A screener marks the few objects that make a bag suspect; more than this is not a screening decision.
inline constexpr std::size_t kMaxMarksPerDecision = 32;
// A bag shows at most this many scanner alarms (the threat objects of the reports that came with its scan, the most
// probable first); a report with more says how many were left out.
inline constexpr std::size_t kMaxAlarmsPerBag = 32;
// A mark's free-text note, in bytes of UTF-8.
inline constexpr std::size_t kMaxMarkNoteBytes = 500;
// Marks are world points in millimetres; a luggage tunnel is under two metres wide, so ten metres either side of the
// origin holds every real bag while keeping absurd numbers out.
inline constexpr double kMaxMarkCoordinateMm = 10'000.0;
// A verdict or a mark label on the wire is one short word; a longer string is refused before it is looked up.
inline constexpr std::size_t kMaxScreeningWordBytes = 16;

// The lease token: this many random bytes, written as lowercase hex (twice as many characters).
inline constexpr std::size_t kLeaseTokenBytes = 16;
// What a request may carry as a lease token: anything much longer than the store's tokens is not one.
inline constexpr std::size_t kMaxLeaseTokenBytes = 64;
// Leases (--lease-s): shorter than a second cannot be renewed in time over a network; longer than an hour keeps a bag
// from the queue too long when a screener walks away.
inline constexpr std::int64_t kMinLeaseS = 1;
inline constexpr std::int64_t kMaxLeaseS = 60 * 60;
inline constexpr std::int64_t kMinLeaseMs = kMinLeaseS * 1000;
inline constexpr std::int64_t kMaxLeaseMs = kMaxLeaseS * 1000;
// Listings (bags, audit records) return at most this many rows a page (`limit`); callers page on with the returned
// cursor.
inline constexpr int kMaxPageLimit = 1000;
inline constexpr int kDefaultPageLimit = 100;

namespace vocabulary_detail {

template <typename Enum, std::size_t N>
constexpr std::string_view nameOf(const std::array<std::string_view, N>& names, Enum value) {
  const auto index = static_cast<std::size_t>(value);
  return index < N ? names[index] : std::string_view("unknown");
}

template <typename Enum, std::size_t N>
constexpr std::optional<Enum> lookUp(const std::array<std::string_view, N>& names, std::string_view text) {
  for (std::size_t i = 0; i < N; ++i) {
    if (names[i] == text) return static_cast<Enum>(i);
  }
  return std::nullopt;
}

template <std::size_t N>
constexpr bool fitsWord(const std::array<std::string_view, N>& names) {
  for (const auto name : names) {
    if (name.empty() || name.size() > kMaxScreeningWordBytes) return false;
  }
  return true;
}

}  // namespace vocabulary_detail

static_assert(vocabulary_detail::fitsWord(kVerdictNames) && vocabulary_detail::fitsWord(kMarkLabelNames) &&
              vocabulary_detail::fitsWord(kAlarmAnswerNames) && vocabulary_detail::fitsWord(kCandidateOutcomeNames));
static_assert(2 * kLeaseTokenBytes <= kMaxLeaseTokenBytes, "the store's own tokens must pass the wire's bound");

// "unknown" for a value outside the enumeration; nullopt for a word that is not one of its spellings.
constexpr std::string_view toString(ScreeningVerdict v) { return vocabulary_detail::nameOf(kVerdictNames, v); }
constexpr std::string_view toString(MarkLabel v) { return vocabulary_detail::nameOf(kMarkLabelNames, v); }
constexpr std::string_view toString(BagSource v) { return vocabulary_detail::nameOf(kBagSourceNames, v); }
constexpr std::string_view toString(BagStatus v) { return vocabulary_detail::nameOf(kBagStatusNames, v); }
constexpr std::string_view toString(AlarmAnswer v) { return vocabulary_detail::nameOf(kAlarmAnswerNames, v); }
constexpr std::string_view toString(CandidateOutcome v) { return vocabulary_detail::nameOf(kCandidateOutcomeNames, v); }
constexpr std::optional<ScreeningVerdict> parseVerdict(std::string_view text) {
  return vocabulary_detail::lookUp<ScreeningVerdict>(kVerdictNames, text);
}
constexpr std::optional<MarkLabel> parseMarkLabel(std::string_view text) {
  return vocabulary_detail::lookUp<MarkLabel>(kMarkLabelNames, text);
}
constexpr std::optional<BagSource> parseBagSource(std::string_view text) {
  return vocabulary_detail::lookUp<BagSource>(kBagSourceNames, text);
}
constexpr std::optional<BagStatus> parseBagStatus(std::string_view text) {
  return vocabulary_detail::lookUp<BagStatus>(kBagStatusNames, text);
}
constexpr std::optional<AlarmAnswer> parseAlarmAnswer(std::string_view text) {
  return vocabulary_detail::lookUp<AlarmAnswer>(kAlarmAnswerNames, text);
}
constexpr std::optional<CandidateOutcome> parseCandidateOutcome(std::string_view text) {
  return vocabulary_detail::lookUp<CandidateOutcome>(kCandidateOutcomeNames, text);
}

// The spellings as a message lists them: "knife, gun, ied, liquid, other".
template <std::size_t N>
std::string joinedNames(const std::array<std::string_view, N>& names, std::string_view lastSeparator = ", ") {
  std::string out;
  for (std::size_t i = 0; i < N; ++i) {
    if (i > 0) out += i + 1 == N ? lastSeparator : std::string_view(", ");
    out += names[i];
  }
  return out;
}

}  // namespace unveil::protocol
