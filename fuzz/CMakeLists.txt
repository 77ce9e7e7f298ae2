# SPDX-License-Identifier: Apache-2.0
# libFuzzer targets (clang only; configure with -DLSKIT_FUZZ=ON, see docs/fuzzing.md). Not built by
# CI. Each target compiles just the lskit sources its code path needs, instrumented for coverage
# (fuzzer-no-link, added to lskit_flags by the top-level CMakeLists.txt); OpenVDB itself is the
# system library and is not instrumented.
set(_src ${PROJECT_SOURCE_DIR}/lib/src)
set(LSKIT_FUZZ_SCENE_SOURCES ${_src}/scene.cpp ${_src}/shape.cpp ${_src}/primitives.cpp ${_src}/quadric.cpp
    ${_src}/transform.cpp ${_src}/error.cpp ${_src}/estimate.cpp
    # mesh nodes (a scene can name a mesh file): the mesh code, and what it uses (vdb_io, rasterize)
    ${_src}/mesh.cpp ${_src}/mesh_io.cpp ${_src}/mesh_solid.cpp ${_src}/vdb_io.cpp ${_src}/vdb_validate.cpp
    ${_src}/rasterize.cpp ${_src}/colormap.cpp)
set(LSKIT_FUZZ_VDB_SOURCES ${_src}/vdb_io.cpp ${_src}/vdb_validate.cpp ${_src}/error.cpp)
foreach(name scene vdb)
  string(TOUPPER ${name} upper)
  add_executable(${name}_fuzzer ${name}_fuzzer.cpp ${LSKIT_FUZZ_${upper}_SOURCES})
  set_target_properties(${name}_fuzzer PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
  target_include_directories(${name}_fuzzer PRIVATE ${PROJECT_SOURCE_DIR}/lib/include)
  target_compile_definitions(${name}_fuzzer PRIVATE GLM_FORCE_CXX17 LSKIT_VERSION="${PROJECT_VERSION}")
  target_link_libraries(${name}_fuzzer PRIVATE OpenVDB::openvdb TBB::tbb glm::glm nlohmann_json::nlohmann_json
    lskit_flags)
  target_link_options(${name}_fuzzer PRIVATE -fsanitize=fuzzer)
endforeach()
