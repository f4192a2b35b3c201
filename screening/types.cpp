// The stored spellings of the store's own enumerations (roles, errors), and the role rules.
#include "screening/types.h"

#include <filesystem>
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

constexpr std::pair<Role, std::string_view> kRoleNames[] = {{Role::kScreener, "screener"},
                                                            {Role::kLevel2, "level2"},
                                                            {Role::kSupervisor, "supervisor"},
                                                            {Role::kSystem, "system"}};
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
    {StoreErrorCode::kBagUnavailable, "bag_unavailable"},
    {StoreErrorCode::kStoreMissing, "store_missing"},
    {StoreErrorCode::kNotAStore, "not_a_store"},
    {StoreErrorCode::kStoreCorrupt, "store_corrupt"},
    {StoreErrorCode::kSchemaTooNew, "schema_too_new"},
    {StoreErrorCode::kSchemaTooOld, "schema_too_old"},
    {StoreErrorCode::kUnavailable, "store_unavailable"},
    {StoreErrorCode::kBackend, "store_error"},
};

}  // namespace

std::string_view toString(Role role) { return nameOf(kRoleNames, role); }
std::string_view toString(StoreErrorCode code) { return nameOf(kErrorNames, code); }
std::optional<Role> parseRole(std::string_view text) { return lookUp(kRoleNames, text); }

std::string duplicateScanMessage(const Bag& earlier) {
  std::string state(toString(earlier.status));
  if (earlier.status == BagStatus::kDecided && earlier.finalVerdict) {
    state += " " + std::string(toString(*earlier.finalVerdict));
  }
  if (earlier.status != BagStatus::kDecided) state += " at level " + std::to_string(earlier.level);
  return "a byte-identical scan is bag " + std::to_string(earlier.id) + " already (" +
         std::filesystem::path(earlier.filePath).filename().string() + ", " + state +
         "): a scan is screened once";
}

bool mayScreenLevel(Role role, int level) {
  if (level == 1) return role == Role::kScreener || role == Role::kLevel2 || role == Role::kSupervisor;
  if (level == 2) return role == Role::kLevel2 || role == Role::kSupervisor;
  return false;
}

}  // namespace unveil::screening
