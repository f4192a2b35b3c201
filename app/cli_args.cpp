// Option parsing for the unveil command-line tool.
#include "app/cli_args.h"

#include <cmath>
#include <cstdlib>

namespace unveil {

CliArgs::CliArgs(int argc, char** argv, int first, const std::map<std::string, int>& valued,
                 const std::vector<std::string>& flags) {
  for (int i = first; i < argc; ++i) {
    const std::string arg = argv[i];
    if (const auto it = valued.find(arg); it != valued.end()) {
      if (i + it->second >= argc) throw UsageError(arg + " needs " + std::to_string(it->second) + " value(s)");
      auto& v = values_[arg];
      v.clear();
      for (int k = 0; k < it->second; ++k) v.push_back(argv[++i]);
      continue;
    }
    bool isFlag = false;
    for (const auto& f : flags) isFlag = isFlag || f == arg;
    if (!isFlag) throw UsageError("unknown option '" + arg + "'");
    values_[arg] = {};
  }
}

std::optional<std::string> CliArgs::get(const std::string& name) const {
  const auto it = values_.find(name);
  if (it == values_.end() || it->second.empty()) return std::nullopt;
  return it->second.front();
}

std::string CliArgs::require(const std::string& name) const {
  const auto v = get(name);
  if (!v) throw UsageError("missing required option " + name);
  return *v;
}

const std::vector<std::string>& CliArgs::all(const std::string& name) const {
  static const std::vector<std::string> kNone;
  const auto it = values_.find(name);
  return it == values_.end() ? kNone : it->second;
}

double CliArgs::toDouble(const std::string& name, const std::string& text) const {
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || *end != '\0' || !std::isfinite(v)) throw UsageError(name + ": '" + text + "' is not a number");
  return v;
}

int CliArgs::getInt(const std::string& name, int fallback, int lo, int hi) const {
  const auto v = get(name);
  if (!v) return fallback;
  const double d = toDouble(name, *v);
  if (d != std::floor(d) || d < lo || d > hi) {
    throw UsageError(name + " must be an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  }
  return static_cast<int>(d);
}

}  // namespace unveil
