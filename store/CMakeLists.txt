# The map file (HDF5). Depends on core and HDF5 only, so that the server can link it
# without the pipeline's geometry libraries.
graspmap_library(store SOURCES src/map_file.cpp src/map_stats.cpp src/export.cpp)
target_link_libraries(graspmap_store PUBLIC graspmap::core PRIVATE HDF5::HDF5)
