// The last few values computed for their keys, most recent first: tables derived from a volume per transfer function.
#pragma once

#include <cstddef>
#include <memory>
#include <mutex>
#include <utility>
#include <vector>

namespace unveil {

// Thread-safe. A value is computed outside the lock: two callers that miss together both compute it, and since a
// value depends on its key alone, either result serves.
template <class Key, class Value>
class RecentValues {
 public:
  explicit RecentValues(std::size_t capacity) : capacity_(capacity) {}

  template <class Compute>
  std::shared_ptr<const Value> get(const Key& key, Compute&& compute) {
    {
      std::lock_guard lock(mutex_);
      for (auto it = entries_.begin(); it != entries_.end(); ++it) {
        if (!(it->first == key)) continue;
        auto entry = std::move(*it);
        entries_.erase(it);
        entries_.insert(entries_.begin(), entry);
        return entry.second;
      }
    }
    auto value = std::make_shared<const Value>(compute());
    std::lock_guard lock(mutex_);
    entries_.insert(entries_.begin(), {key, value});
    if (entries_.size() > capacity_) entries_.pop_back();
    return value;
  }

  bool contains(const Key& key) const {
    std::lock_guard lock(mutex_);
    for (const auto& entry : entries_) {
      if (entry.first == key) return true;
    }
    return false;
  }

 private:
  std::size_t capacity_;
  mutable std::mutex mutex_;
  std::vector<std::pair<Key, std::shared_ptr<const Value>>> entries_;
};

}  // namespace unveil
