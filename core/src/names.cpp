#include "graspmap/core/names.h"

#include <algorithm>
#include <cctype>
#include <numeric>

#include <fmt/format.h>

namespace graspmap {

int EditDistance(std::string_view a, std::string_view b) {
  // One row of the Wagner-Fischer table.
  std::vector<int> row(b.size() + 1);
  std::iota(row.begin(), row.end(), 0);
  for (std::size_t i = 1; i <= a.size(); ++i) {
    int diagonal = row[0];
    row[0] = static_cast<int>(i);
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const int up = row[j];
      const bool same = std::tolower(static_cast<unsigned char>(a[i - 1])) == std::tolower(static_cast<unsigned char>(b[j - 1]));
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (same ? 0 : 1)});
      diagonal = up;
    }
  }
  return row[b.size()];
}

std::string ClosestName(std::string_view name, const std::vector<std::string>& candidates) {
  const int limit = std::min(2, (static_cast<int>(name.size()) + 1) / 3);
  int best = limit + 1;
  std::string out;
  for (const auto& c : candidates) {
    const int d = EditDistance(name, c);
    if (d < best && c != name) {
      best = d;
      out = c;
    }
  }
  return out;
}

std::string DidYouMean(std::string_view name, const std::vector<std::string>& candidates) {
  const std::string c = ClosestName(name, candidates);
  return c.empty() ? std::string() : fmt::format("; did you mean \"{}\"?", c);
}

}  // namespace graspmap
