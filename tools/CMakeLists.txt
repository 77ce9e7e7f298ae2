# SPDX-License-Identifier: Apache-2.0
# The CLI: one file per verb, on top of the three library layers.
set(LSKIT_CLI_SOURCES
  lskit/accuracy.cpp
  lskit/allocator.cpp
  lskit/analyze.cpp
  lskit/build.cpp
  lskit/convert.cpp
  lskit/filter.cpp
  lskit/format.cpp
  lskit/glyphs.cpp
  lskit/grids.cpp
  lskit/info.cpp
  lskit/main.cpp
  lskit/merge.cpp
  lskit/mesh.cpp
  lskit/options.cpp
  lskit/progress.cpp
  lskit/render.cpp)
# The MPI side of lskit build in its own target, so that nothing else includes or links MPI;
# without LSKIT_MPI the same file is a world of one process.
add_library(lskit_cli_mpi STATIC lskit/mpi_world.cpp lskit/mpi_world.h)
target_link_libraries(lskit_cli_mpi PRIVATE lskit_flags)
if(LSKIT_MPI)
  target_link_libraries(lskit_cli_mpi PRIVATE MPI::MPI_C)
  target_compile_definitions(lskit_cli_mpi PRIVATE LSKIT_HAVE_MPI=1)
endif()
add_executable(lskit_cli ${LSKIT_CLI_SOURCES} lskit/cli.h lskit/mpi_world.h lskit/options.h lskit/progress.h)
set_target_properties(lskit_cli PROPERTIES OUTPUT_NAME lskit RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
target_link_libraries(lskit_cli PRIVATE lskit::core lskit::io lskit::render lskit_cli_mpi CLI11::CLI11
  nlohmann_json::nlohmann_json lskit_flags)
target_compile_definitions(lskit_cli PRIVATE LSKIT_VERSION="${PROJECT_VERSION}")
lskit_use_pch(lskit_cli)
if(LSKIT_JEMALLOC)
  # The executable's malloc (see lskit/allocator.cpp); not the library's or the Python module's.
  target_link_libraries(lskit_cli PRIVATE PkgConfig::JEMALLOC)
  set_source_files_properties(lskit/allocator.cpp PROPERTIES COMPILE_DEFINITIONS LSKIT_HAVE_JEMALLOC=1
    SKIP_UNITY_BUILD_INCLUSION ON)
endif()
if(LSKIT_UNITY_BUILD)
  set_target_properties(lskit_cli PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 5)
endif()

if(LSKIT_BUILD_BENCH)
  foreach(name bench_particles bench_scene bench_sphere)
    # Not part of the default build (ALL): only scripts/bench.py needs them, and it builds them.
    add_executable(${name} EXCLUDE_FROM_ALL bench/${name}.cpp)
    set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
    target_link_libraries(${name} PRIVATE lskit::lskit lskit_flags)
    lskit_use_pch(${name})
  endforeach()
endif()
