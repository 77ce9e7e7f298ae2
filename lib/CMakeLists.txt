# SPDX-License-Identifier: Apache-2.0
# The library in three layers, each a static library with an explicit source list. The dependency
# arrows point one way: lskit::core ← lskit::io ← lskit::render (← the CLI). A lower layer never
# includes a higher layer's header; where core needs something a higher layer provides (reading a
# mesh file named by a scene), the caller injects it (scene.h's MeshReader).
#
# To add a source file: put it in its layer's list below (alphabetical), its public header (if
# any) in LSKIT_PUBLIC_HEADERS.

# lskit::core — scenes, shapes, quadrics, rasterizing, CSG, redistancing, build, estimate,
# operators, mesh extraction. Links OpenVDB, TBB, GLM and nlohmann-json only: no files formats, no
# pictures. colormap.cpp is here because Mesh carries per-vertex colours (plain arithmetic, no
# library); the render layer reuses it.
set(LSKIT_CORE_SOURCES
  src/accuracy.cpp
  src/accuracy_report.cpp
  src/analyze.cpp
  src/build.cpp
  src/colormap.cpp
  src/content_uuid.cpp
  src/csg.cpp
  src/derived_grids.cpp
  src/edit_distance.cpp
  src/error.cpp
  src/estimate.cpp
  src/function_operators.cpp
  src/level_set_ops.cpp
  src/level_set_ops_accuracy.cpp
  src/level_set_ops_build.cpp
  src/mesh.cpp
  src/mesh_solid.cpp
  src/openvdb_init.cpp
  src/operators.cpp
  src/point_file.cpp
  src/primitives.cpp
  src/profile.cpp
  src/quadric.cpp
  src/rasterize.cpp
  src/redistance.cpp
  src/redistance_search.cpp
  src/scene.cpp
  src/shape.cpp
  src/shard.cpp
  src/sphere_set.cpp
  src/transform.cpp
  src/union_raster.cpp
  src/warp.cpp
  src/warp_accuracy.cpp
  src/warp_build.cpp)
set(LSKIT_CORE_PRIVATE_HEADERS
  src/build_piece.h
  src/central4_stencils.h
  src/distance_functors.h
  src/level_set_ops_build.h
  src/median27.h
  src/quadric_batch.inc
  src/rasterize_kernel.h
  src/redistance_search.h
  src/simd_level.h
  src/warp_build.h)

# lskit::io — reading, validating and writing .vdb files; mesh file formats; atomic writes.
set(LSKIT_IO_SOURCES
  src/atomic_file.cpp
  src/level_set_file.cpp
  src/mesh_io.cpp
  src/mesh_obj.cpp
  src/mesh_ply.cpp
  src/mesh_stl.cpp
  src/nanovdb_io.cpp
  src/output_set.cpp
  src/vdb_archive.cpp
  src/vdb_bytes.cpp
  src/leaf_stream.cpp
  src/vdb_io.cpp
  src/vdb_merge.cpp
  src/vdb_validate.cpp
  src/writeback_file_buf.cpp)

# lskit::render — pictures (libpng), text (FreeType, font found with fontconfig), previews,
# plots, vector glyphs.
set(LSKIT_RENDER_SOURCES
  src/accuracy_plot.cpp
  src/glyphs.cpp
  src/image.cpp
  src/render.cpp)

# Installed under include/lskit/.
set(LSKIT_PUBLIC_HEADERS
  include/lskit/accuracy.h
  include/lskit/accuracy_plot.h
  include/lskit/accuracy_report.h
  include/lskit/analyze.h
  include/lskit/atomic_file.h
  include/lskit/bounds.h
  include/lskit/vec.h
  include/lskit/build.h
  include/lskit/colormap.h
  include/lskit/content_uuid.h
  include/lskit/csg.h
  include/lskit/derived_grids.h
  include/lskit/edit_distance.h
  include/lskit/error.h
  include/lskit/estimate.h
  include/lskit/function_operators.h
  include/lskit/glyphs.h
  include/lskit/image.h
  include/lskit/leaf_stream.h
  include/lskit/level_set_file.h
  include/lskit/level_set_ops.h
  include/lskit/level_set_ops_accuracy.h
  include/lskit/mesh.h
  include/lskit/mesh_io.h
  include/lskit/mesh_solid.h
  include/lskit/nanovdb_io.h
  include/lskit/openvdb_init.h
  include/lskit/operators.h
  include/lskit/output_set.h
  include/lskit/point_file.h
  include/lskit/primitives.h
  include/lskit/profile.h
  include/lskit/quadric.h
  include/lskit/rasterize.h
  include/lskit/redistance.h
  include/lskit/render.h
  include/lskit/sample.h
  include/lskit/shard.h
  include/lskit/shard_grids.h
  include/lskit/scene.h
  include/lskit/shape.h
  include/lskit/sphere_set.h
  include/lskit/transform.h
  include/lskit/union_raster.h
  include/lskit/vdb_bytes.h
  include/lskit/vdb_io.h
  include/lskit/vdb_merge.h
  include/lskit/vdb_validate.h
  include/lskit/warp.h
  include/lskit/warp_accuracy.h)
set(LSKIT_PUBLIC_HEADERS ${LSKIT_PUBLIC_HEADERS} PARENT_SCOPE)
list(TRANSFORM LSKIT_PUBLIC_HEADERS PREPEND ${CMAKE_CURRENT_SOURCE_DIR}/ OUTPUT_VARIABLE _lskit_headers_abs)
set(LSKIT_PUBLIC_HEADERS_ABS ${_lskit_headers_abs} PARENT_SCOPE)

# lskit_add_layer(NAME SOURCES ...): the static library lskit_NAME, exported as lskit::NAME.
# lskit_flags is a build-only interface (warnings, sanitizers), not part of the installed targets.
function(lskit_add_layer name)
  cmake_parse_arguments(L "" "" "SOURCES" ${ARGN})
  add_library(lskit_${name} STATIC ${L_SOURCES})
  add_library(lskit::${name} ALIAS lskit_${name})
  set_target_properties(lskit_${name} PROPERTIES EXPORT_NAME ${name})
  target_include_directories(lskit_${name} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_compile_definitions(lskit_${name} PUBLIC GLM_FORCE_CXX17)
  target_link_libraries(lskit_${name} PRIVATE $<BUILD_INTERFACE:lskit_flags>)
  lskit_use_pch(lskit_${name})
endfunction()

lskit_add_layer(core SOURCES ${LSKIT_CORE_SOURCES} ${LSKIT_CORE_PRIVATE_HEADERS})
target_compile_definitions(lskit_core PRIVATE LSKIT_VERSION="${PROJECT_VERSION}")
target_link_libraries(lskit_core
  PUBLIC OpenVDB::openvdb TBB::tbb glm::glm
  PRIVATE nlohmann_json::nlohmann_json)

lskit_add_layer(io SOURCES ${LSKIT_IO_SOURCES} src/mesh_format.h src/vdb_archive.h src/writeback_file_buf.h)
target_link_libraries(lskit_io PUBLIC lskit_core)
# NanoVDB (Debian libnanovdb-dev) is header-only; only nanovdb_io.cpp includes it.
find_path(LSKIT_NANOVDB_INCLUDE_DIR nanovdb/NanoVDB.h REQUIRED)
target_include_directories(lskit_io PRIVATE ${LSKIT_NANOVDB_INCLUDE_DIR})

lskit_add_layer(render SOURCES ${LSKIT_RENDER_SOURCES})
target_link_libraries(lskit_render
  PUBLIC lskit_io
  PRIVATE PNG::PNG Freetype::Freetype Fontconfig::Fontconfig)

# Unity groups (LSKIT_UNITY_BUILD, see lskit_unity_groups): the small sources of each layer are
# compiled together, a group per subject; the heavy ones (each instantiates its own OpenVDB tools
# or rasterizer kernels) stay alone, so that -j2 keeps both cores busy.
lskit_unity_groups(lskit_core DIR src/ GROUPS
  "reports: accuracy accuracy_report analyze warp_accuracy"
  "scene: build csg derived_grids estimate function_operators scene shape"
  "basics: colormap content_uuid edit_distance error openvdb_init point_file primitives quadric sphere_set transform")
lskit_unity_groups(lskit_io DIR src/ GROUPS
  "mesh_files: atomic_file mesh_io mesh_obj mesh_ply mesh_stl output_set"
  "vdb_files: level_set_file vdb_archive vdb_bytes vdb_merge vdb_validate")
lskit_unity_groups(lskit_render DIR src/ GROUPS
  "render: accuracy_plot glyphs image render")

# Everything at once (what the CLI, the benchmarks and the test suite link), for compatibility
# with the single library of lskit 0.1: lskit::lskit.
add_library(lskit_all INTERFACE)
add_library(lskit::lskit ALIAS lskit_all)
set_target_properties(lskit_all PROPERTIES EXPORT_NAME lskit)
target_link_libraries(lskit_all INTERFACE lskit_core lskit_io lskit_render)
