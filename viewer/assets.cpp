// The viewer bundle (viewer/CMakeLists.txt), compiled in with the assembler's .incbin so
// that the executable carries it and nothing has to be found at run time.
#include "assets.h"

#ifdef GRASPMAP_VIEWER_BUNDLE
asm(".section .rodata\n"
    ".balign 16\n"
    "graspmap_viewer_bundle_begin:\n"
    ".incbin \"" GRASPMAP_VIEWER_BUNDLE "\"\n"
    "graspmap_viewer_bundle_end:\n"
    ".byte 0\n"
    ".previous\n");
extern "C" const char graspmap_viewer_bundle_begin[];
extern "C" const char graspmap_viewer_bundle_end[];
#endif

namespace graspmap::viewer {

std::string_view ViewerBundle() {
#ifdef GRASPMAP_VIEWER_BUNDLE
  return {graspmap_viewer_bundle_begin, static_cast<std::size_t>(graspmap_viewer_bundle_end - graspmap_viewer_bundle_begin)};
#else
  return {};
#endif
}

}  // namespace graspmap::viewer
