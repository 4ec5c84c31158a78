#pragma once
// Errors raised at graspmap's boundaries (files, flags, requests). Expected outcomes of
// algorithms (no reachable points, not force closure, ...) are enum results instead.
#include <stdexcept>
#include <string>
#include <utility>

#include <fmt/format.h>

namespace graspmap {

// A user-facing error whose message is one line naming the file, field and value.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

template <typename... Args>
[[noreturn]] void Fail(fmt::format_string<Args...> format, Args&&... args) {
  throw Error(fmt::format(format, std::forward<Args>(args)...));
}

// Release-mode check: throws Error with the formatted message when `condition` is false.
template <typename... Args>
void Require(bool condition, fmt::format_string<Args...> format, Args&&... args) {
  if (!condition) throw Error(fmt::format(format, std::forward<Args>(args)...));
}

}  // namespace graspmap
