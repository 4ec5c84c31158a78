#pragma once
#include <filesystem>
#include <string>
#include <string_view>

namespace graspmap {

// Directory of bundled data of one kind ("hands" or "objects"). Looked up, in order, in
// $GRASPMAP_DATA_DIR/<kind>, <executable>/../share/graspmap/<kind>, and the source tree's
// <kind>/data. Throws Error listing the places tried when none exists.
std::filesystem::path BundledDataDir(std::string_view kind);

// Per-user cache directory: $GRASPMAP_CACHE_DIR, else $XDG_CACHE_HOME/graspmap, else
// $HOME/.cache/graspmap. Created on demand.
std::filesystem::path CacheDir();

// This program's own file (/proc/self/exe), for running itself as a helper; empty when
// the system does not say.
std::filesystem::path ExecutablePath();

std::string Version();
// The git commit graspmap was built from ("+dirty" with local changes), or "unknown".
std::string GitCommit();

}  // namespace graspmap
