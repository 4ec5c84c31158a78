#pragma once
// "Did you mean" for names a user typed (sidecar and job keys, link names): the closest
// known name by edit distance, offered only when it is a likely typo.
#include <string>
#include <string_view>
#include <vector>

namespace graspmap {

// Levenshtein distance, case-insensitive (ASCII).
int EditDistance(std::string_view a, std::string_view b);

// The candidate closest to `name` when it is within min(2, (length + 1) / 3) edits (so
// "kz" finds "k_z", "fingertip2" finds "fingertip_2", and "x" finds nothing); empty
// otherwise. Ties go to the first candidate.
std::string ClosestName(std::string_view name, const std::vector<std::string>& candidates);

// "; did you mean \"k_z\"?" for messages, or "" when nothing is close.
std::string DidYouMean(std::string_view name, const std::vector<std::string>& candidates);

}  // namespace graspmap
