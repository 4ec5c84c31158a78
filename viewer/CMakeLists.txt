# The viewer: viewer/src/*.js with three.js from the npm registry (versions pinned in
# package-lock.json; tools/setup.sh runs `npm ci --prefix viewer`), bundled by esbuild into
# one script that is compiled into the graspmap executable, so that `graspmap view` and
# `graspmap compare --html` write self-contained pages without needing node at run time.
set(_modules ${CMAKE_CURRENT_SOURCE_DIR}/node_modules)
set(_esbuild ${_modules}/.bin/esbuild)
set(_bundle ${CMAKE_CURRENT_BINARY_DIR}/graspmap-viewer.js)
file(GLOB _sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.js ${CMAKE_CURRENT_SOURCE_DIR}/src/*.css)

add_library(graspmap_viewer_assets OBJECT assets.cpp)
graspmap_warnings(graspmap_viewer_assets)
if(EXISTS ${_esbuild} AND EXISTS ${_modules}/three/package.json)
  add_custom_command(OUTPUT ${_bundle}
    COMMAND ${_esbuild} ${CMAKE_CURRENT_SOURCE_DIR}/src/main.js --bundle --format=iife --minify --target=es2020
            --loader:.css=text --legal-comments=eof --log-level=warning --outfile=${_bundle}
    DEPENDS ${_sources} ${CMAKE_CURRENT_SOURCE_DIR}/package-lock.json
    COMMENT "Bundling the viewer (three.js + viewer/src) with esbuild"
    VERBATIM)
  add_custom_target(graspmap_viewer_bundle DEPENDS ${_bundle})
  add_dependencies(graspmap_viewer_assets graspmap_viewer_bundle)
  target_compile_definitions(graspmap_viewer_assets PRIVATE GRASPMAP_VIEWER_BUNDLE="${_bundle}")
  set_source_files_properties(assets.cpp PROPERTIES OBJECT_DEPENDS ${_bundle})
  set(GRASPMAP_HAVE_VIEWER ON PARENT_SCOPE)
else()
  message(WARNING "viewer: ${_modules} has no three.js or esbuild; `graspmap view` will say how to get them "
                  "(npm ci --prefix viewer, then re-run cmake). tools/setup.sh does this.")
  set(GRASPMAP_HAVE_VIEWER OFF PARENT_SCOPE)
endif()
