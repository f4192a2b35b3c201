// A small command-line option reader: --name value pairs and flags, with errors that name the option.
#pragma once

#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace unveil {

class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class CliArgs {
 public:
  // valued: options that take N values (e.g. {"--px", 2}); flags take none. Unknown options are errors.
  CliArgs(int argc, char** argv, int first, const std::map<std::string, int>& valued,
          const std::vector<std::string>& flags);

  bool has(const std::string& name) const { return values_.count(name) > 0; }
  std::optional<std::string> get(const std::string& name) const;
  std::string require(const std::string& name) const;
  const std::vector<std::string>& all(const std::string& name) const;
  int getInt(const std::string& name, int fallback, int lo, int hi) const;
  double toDouble(const std::string& name, const std::string& text) const;

 private:
  std::map<std::string, std::vector<std::string>> values_;
};

}  // namespace unveil
