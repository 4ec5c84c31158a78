#pragma once
#include <string_view>

namespace graspmap::viewer {

// The bundled viewer script (three.js included); empty when the build had no node_modules.
std::string_view ViewerBundle();

}  // namespace graspmap::viewer
