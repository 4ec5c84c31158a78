#pragma once
#include <filesystem>
#include <functional>
#include <string>

#include <gtest/gtest.h>

namespace graspmap::test {

// A fresh, empty directory under the build tree for one test.
std::filesystem::path FreshDir(const std::string& name);
void WriteFile(const std::filesystem::path& path, const std::string& text);
std::string ReadFile(const std::filesystem::path& path);
// Runs f and returns the message of the graspmap::Error it throws ("" if none).
std::string ErrorOf(const std::function<void()>& f);

}  // namespace graspmap::test
