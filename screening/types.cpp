// The stored spellings of the model's enumerations, and the role rules.
#include "screening/types.h"

#include <utility>

namespace unveil::screening {

namespace {

template <typename Enum, std::size_t N>
std::optional<Enum> lookUp(const std::pair<Enum, std::string_view> (&names)[N], std::string_view text) {
  for (const auto& [value, name] : names) {
    if (name == text) return value;
  }
  return std::nullopt;
}

template <typename Enum, std::size_t N>
std::string_view nameOf(const std::pair<Enum, std::string_view> (&names)[N], Enum value) {
  for (const auto& [v, name] : names) {
    if (v == value) return name;
  }
  return "unknown";
}

constexpr std::pair<BagSource, std::string_view> kSourceNames[] = {{BagSource::kInbox, "inbox"},
                                                                   {BagSource::kUpload, "upload"}};
constexpr std::pair<BagStatus, std::string_view> kStatusNames[] = {{BagStatus::kQueued, "queued"},
                                                                   {BagStatus::kAssigned, "assigned"},
                                                                   {BagStatus::kDecided, "decided"},
                                                                   {BagStatus::kRejected, "rejected"}};
constexpr std::pair<Role, std::string_view> kRoleNames[] = {{Role::kScreener, "screener"},
                                                            {Role::kLevel2, "level2"},
                                                            {Role::kSupervisor, "supervisor"},
                                                            {Role::kSystem, "system"}};
constexpr std::pair<Verdict, std::string_view> kVerdictNames[] = {{Verdict::kClear, "clear"},
                                                                  {Verdict::kSuspect, "suspect"}};
constexpr std::pair<MarkLabel, std::string_view> kLabelNames[] = {{MarkLabel::kKnife, "knife"},
                                                                  {MarkLabel::kGun, "gun"},
                                                                  {MarkLabel::kIed, "ied"},
                                                                  {MarkLabel::kLiquid, "liquid"},
                                                                  {MarkLabel::kOther, "other"}};
constexpr std::pair<StoreErrorCode, std::string_view> kErrorNames[] = {
    {StoreErrorCode::kInvalidInput, "invalid_input"},
    {StoreErrorCode::kInvalidMark, "invalid_mark"},
    {StoreErrorCode::kUnknownBag, "unknown_bag"},
    {StoreErrorCode::kDuplicateBag, "duplicate_bag"},
    {StoreErrorCode::kLeaseLost, "lease_lost"},
    {StoreErrorCode::kLeaseExpired, "lease_expired"},
    {StoreErrorCode::kAlreadyDecided, "already_decided"},
    {StoreErrorCode::kBagRejected, "bag_rejected"},
    {StoreErrorCode::kNotPermitted, "not_permitted"},
    {StoreErrorCode::kAlreadyHolding, "already_holding"},
    {StoreErrorCode::kStoreMissing, "store_missing"},
    {StoreErrorCode::kNotAStore, "not_a_store"},
    {StoreErrorCode::kStoreCorrupt, "store_corrupt"},
    {StoreErrorCode::kSchemaTooNew, "schema_too_new"},
    {StoreErrorCode::kSchemaTooOld, "schema_too_old"},
    {StoreErrorCode::kUnavailable, "store_unavailable"},
    {StoreErrorCode::kBackend, "store_error"},
};

}  // namespace

std::string_view toString(BagSource source) { return nameOf(kSourceNames, source); }
std::string_view toString(BagStatus status) { return nameOf(kStatusNames, status); }
std::string_view toString(Role role) { return nameOf(kRoleNames, role); }
std::string_view toString(Verdict verdict) { return nameOf(kVerdictNames, verdict); }
std::string_view toString(MarkLabel label) { return nameOf(kLabelNames, label); }
std::string_view toString(StoreErrorCode code) { return nameOf(kErrorNames, code); }
std::optional<BagSource> parseBagSource(std::string_view text) { return lookUp(kSourceNames, text); }
std::optional<BagStatus> parseBagStatus(std::string_view text) { return lookUp(kStatusNames, text); }
std::optional<Role> parseRole(std::string_view text) { return lookUp(kRoleNames, text); }
std::optional<Verdict> parseVerdict(std::string_view text) { return lookUp(kVerdictNames, text); }
std::optional<MarkLabel> parseMarkLabel(std::string_view text) { return lookUp(kLabelNames, text); }

bool mayScreenLevel(Role role, int level) {
  if (level == 1) return role == Role::kScreener || role == Role::kLevel2 || role == Role::kSupervisor;
  if (level == 2) return role == Role::kLevel2 || role == Role::kSupervisor;
  return false;
}

}  // namespace unveil::screening
