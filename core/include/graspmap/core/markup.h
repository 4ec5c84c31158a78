#pragma once
// Text for XML and HTML: the MJCF of the physics check, the viewer's page.
#include <string>
#include <string_view>

namespace graspmap {

// s with the five characters XML reserves (& < > " ') as entities.
std::string EscapeMarkup(std::string_view s);

}  // namespace graspmap
