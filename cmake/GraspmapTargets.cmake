# Shared settings for graspmap's own targets.
function(graspmap_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic)
  if(GRASPMAP_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

# graspmap_library(name SOURCES ...): one library target per module folder, with the
# alias graspmap::name, public headers under include/, installed and exported.
function(graspmap_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES" ${ARGN})
  add_library(graspmap_${name} ${ARG_SOURCES})
  add_library(graspmap::${name} ALIAS graspmap_${name})
  set_target_properties(graspmap_${name} PROPERTIES EXPORT_NAME ${name} OUTPUT_NAME graspmap_${name})
  target_include_directories(graspmap_${name} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  graspmap_warnings(graspmap_${name})
  install(TARGETS graspmap_${name} EXPORT graspmapTargets
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
          LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
          RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  install(DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
endfunction()
