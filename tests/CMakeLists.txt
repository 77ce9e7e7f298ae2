# SPDX-License-Identifier: Apache-2.0
find_package(GTest REQUIRED)
include(GoogleTest)
# One test file per module (alphabetical; add new ones here).
set(LSKIT_TEST_SOURCES
  accuracy_report_test.cc
  accuracy_test.cc
  analyze_test.cc
  atomic_file_test.cc
  build_outputs_test.cc
  central4_stencils_test.cc
  cli_options_test.cc
  cli_test.cc
  colormap_test.cc
  content_uuid_test.cc
  csg_test.cc
  estimate_test.cc
  filter_cli_test.cc
  function_operators_test.cc
  image_test.cc
  interop_test.cc
  leaf_stream_test.cc
  level_set_ops_test.cc
  median27_test.cc
  mesh_cli_test.cc
  mesh_io_test.cc
  mesh_solid_test.cc
  mesh_test.cc
  mpi_build_test.cc
  nanovdb_io_test.cc
  operators_test.cc
  output_set_test.cc
  pattern_test.cc
  point_file_test.cc
  primitives_test.cc
  profile_test.cc
  quadric_batch_test.cc
  quadric_test.cc
  rasterize_test.cc
  render_test.cc
  robust_test.cc
  sample_test.cc
  scene_test.cc
  shard_test.cc
  transform_test.cc
  union_raster_test.cc
  vdb_io_test.cc
  vdb_validate_test.cc
  vdb_write_test.cc
  warp_test.cc
  writeback_file_buf_test.cc)
add_executable(lskit_tests ${LSKIT_TEST_SOURCES} test_main.cc central4_derivation.h grid_compare.h shard_scenes.h test_random.h test_util.h)
# The suite covers all three layers and the CLI.
target_link_libraries(lskit_tests PRIVATE lskit::core lskit::io lskit::render GTest::gtest
  nlohmann_json::nlohmann_json lskit_flags)
lskit_use_pch(lskit_tests)
# The test sources are assertions around calls into the libraries, which keep -O3; compiled with
# -O1 they take about half the time (sample_test.cc: 29 CPU-s at -O3, 16 at -O1) and run nearly as
# fast. Arithmetic is the same at every level (no fast-math, -ffp-contract=off), so no result
# changes. The shared precompiled header (built -O3) stays valid at -O1 (it is not at -O0).
if(LSKIT_TEST_OPTIMIZE)
  target_compile_options(lskit_tests PRIVATE $<$<CONFIG:Release>:${LSKIT_TEST_OPTIMIZE}>)
endif()
# nanovdb_io_test.cc reads the .nvdb files back with NanoVDB's own reader (header-only).
target_include_directories(lskit_tests PRIVATE ${LSKIT_NANOVDB_INCLUDE_DIR})
# Every test file includes OpenVDB and instantiates much of it again; compiled in a few batches
# (unity build) the shared part is compiled once per batch instead of once per file. The files of
# one batch share one translation unit, so their file-local helpers must not share a name (kPi,
# sphere(), Case, scenePath(), ... are defined in several files): the groups below keep them
# apart and have about the same compile time. A file in no group is compiled on its own
# (quadric_test.cc has its own struct Affine and a kPi, which every group already has).
set(LSKIT_TEST_UNITY_GROUPS
  "a: cli colormap estimate image operators"
  "b: interop mesh primitives robust"
  "c: accuracy analyze rasterize scene"
  "d: csg leaf_stream mesh_io render vdb_io"
  "e: build_outputs function_operators mesh_cli mesh_solid quadric_batch transform vdb_validate vdb_write"
  "f: accuracy_report content_uuid nanovdb_io sample warp"
  "g: level_set_ops output_set pattern point_file shard union_raster"
  "h: atomic_file central4_stencils cli_options filter_cli mpi_build profile writeback_file_buf")
lskit_unity_groups(lskit_tests SUFFIX _test.cc GROUPS ${LSKIT_TEST_UNITY_GROUPS})
if(LSKIT_UNITY_BUILD)
  # GCC warns when a class derives from a type of an anonymous namespace declared in an included
  # file rather than the main file (a gtest fixture in a unity batch): harmless here.
  target_compile_options(lskit_tests PRIVATE $<$<CXX_COMPILER_ID:GNU>:-Wno-subobject-linkage>)
endif()
target_compile_definitions(lskit_tests PRIVATE
  LSKIT_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  LSKIT_CLI="$<TARGET_FILE:lskit_cli>")
# mpi_build_test.cc runs `mpirun -np K lskit build` when lskit is built with MPI (else it skips).
if(LSKIT_MPI AND MPIEXEC_EXECUTABLE)
  # On this one file only: a target-wide definition would recompile every test file.
  set_source_files_properties(mpi_build_test.cc TARGET_DIRECTORY lskit_tests PROPERTIES
    COMPILE_DEFINITIONS LSKIT_MPIEXEC="${MPIEXEC_EXECUTABLE}")
endif()
add_dependencies(lskit_tests lskit_cli)
# One ctest per test suite (tests/gtest_suites.cmake says why), written when lskit_tests is linked.
set(LSKIT_SUITES_FILE ${CMAKE_CURRENT_BINARY_DIR}/lskit_tests_suites.cmake)
add_custom_command(TARGET lskit_tests POST_BUILD
  COMMAND ${CMAKE_COMMAND} -DTEST_EXECUTABLE=$<TARGET_FILE:lskit_tests> -DOUT=${LSKIT_SUITES_FILE} -DTIMEOUT=600
          -P ${CMAKE_CURRENT_SOURCE_DIR}/gtest_suites.cmake
  VERBATIM)
set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${LSKIT_SUITES_FILE})

# The batched quadric kernels are compiled for AVX-512, AVX2 and the baseline, and the widest the
# processor has is used; run their tests (and the quadric rasterizer's) on the narrower ones too.
foreach(isa avx2 base)
  add_test(NAME QuadricBatch.Simd_${isa}
           COMMAND lskit_tests --gtest_filter=QuadricBatch.*:*RasterizeQuadric.*)
  set_tests_properties(QuadricBatch.Simd_${isa} PROPERTIES ENVIRONMENT LSKIT_SIMD=${isa} TIMEOUT 600 SKIP_RETURN_CODE 77)
endforeach()
# So are the sphere kernels of the one-pass union (union_raster.cpp); the same grids on each.
foreach(isa avx2 base)
  add_test(NAME UnionRaster.Simd_${isa}
           COMMAND lskit_tests --gtest_filter=*UnionRandom.*:UnionRaster.MatchesMinOfSphereDistancesWhereBandIsFloat:UnionRaster.ParticleSetMatchesMinOfSphereDistances)
  set_tests_properties(UnionRaster.Simd_${isa} PROPERTIES ENVIRONMENT LSKIT_SIMD=${isa} TIMEOUT 600)
endforeach()

# The example scenes against the published JSON Schema (Debian's python3-jsonschema).
find_program(LSKIT_SYSTEM_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(LSKIT_SYSTEM_PYTHON)
  add_test(NAME SceneSchema.ExamplesValidate
           COMMAND ${LSKIT_SYSTEM_PYTHON} ${PROJECT_SOURCE_DIR}/data/validate_scenes.py)
endif()

# The layers: lskit::core links alone. lskit_core_closure links the whole core archive and only
# core's dependencies (an undefined reference means a core source calls io or render); built on
# demand by the test, which then checks that none of libpng, FreeType, fontconfig is loaded.
add_executable(lskit_core_closure EXCLUDE_FROM_ALL core_closure.cpp)
target_link_libraries(lskit_core_closure PRIVATE
  -Wl,--whole-archive $<TARGET_FILE:lskit_core> -Wl,--no-whole-archive
  OpenVDB::openvdb TBB::tbb Threads::Threads)
add_dependencies(lskit_core_closure lskit_core)
add_test(NAME Layers.CoreLinksAlone
  COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR} -DPROGRAM=$<TARGET_FILE:lskit_core_closure>
          -P ${CMAKE_CURRENT_SOURCE_DIR}/core_closure.cmake)
set_tests_properties(Layers.CoreLinksAlone PROPERTIES TIMEOUT 600 RESOURCE_LOCK lskit_build_dir)

# An installed lskit used from outside the tree (tests/consumer): install into a fresh prefix,
# find_package(lskit 0.2 CONFIG REQUIRED), link lskit::core, build a sphere, count its voxels.
add_test(NAME Install.ConsumerProject
  COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
          -DWORK_DIR=${PROJECT_BINARY_DIR}/consumer-test -DGENERATOR=${CMAKE_GENERATOR}
          -DCXX_COMPILER=${CMAKE_CXX_COMPILER} -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run.cmake)
set_tests_properties(Install.ConsumerProject PROPERTIES TIMEOUT 900 RESOURCE_LOCK lskit_build_dir)

# The Python module (python/): the pytest files of tests/python, one ctest each, with the module
# from build/python and the CLI they compare against (Debian's python3-pytest, python3-numpy,
# python3-jsonschema, python3-openvdb).
set(LSKIT_PYTHON_TESTS
  build
  nanovdb
  shapes)
if(LSKIT_PYTHON)
  foreach(t ${LSKIT_PYTHON_TESTS})
    add_test(NAME Python.${t}
             COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python/test_${t}.py)
    set_tests_properties(Python.${t} PROPERTIES TIMEOUT 600 ENVIRONMENT
      "PYTHONPATH=${PROJECT_BINARY_DIR}/python;LSKIT_CLI=$<TARGET_FILE:lskit_cli>;LSKIT_SOURCE_DIR=${PROJECT_SOURCE_DIR};PYTHONDONTWRITEBYTECODE=1")
  endforeach()
endif()

# NanoVDB files against NanoVDB's own tools (libnanovdb-tools) and vdb_print: the CLI side of
# tests/python/test_nanovdb.py (with LSKIT_PYTHON it also compares the module's files: Python.nanovdb).
find_program(LSKIT_NANOVDB_PRINT nanovdb_print)
if(LSKIT_SYSTEM_PYTHON AND LSKIT_NANOVDB_PRINT AND NOT LSKIT_PYTHON)
  add_test(NAME NanoVdb.CliAgainstNanoVdbTools
           COMMAND ${LSKIT_SYSTEM_PYTHON} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python/test_nanovdb.py)
  set_tests_properties(NanoVdb.CliAgainstNanoVdbTools PROPERTIES TIMEOUT 600 ENVIRONMENT
    "LSKIT_CLI=$<TARGET_FILE:lskit_cli>;LSKIT_SOURCE_DIR=${PROJECT_SOURCE_DIR};PYTHONDONTWRITEBYTECODE=1")
endif()

# The Blender add-on (tools/blender/lskit_blender.py), headless, one Blender start: import a scene,
# check the surface's bounds against the scene's within a voxel, and the error report.
find_program(LSKIT_BLENDER blender)
if(LSKIT_BLENDER)
  add_test(NAME Blender.ImportScene
           COMMAND ${LSKIT_BLENDER} --background --factory-startup --python-exit-code 1
                   --python ${CMAKE_CURRENT_SOURCE_DIR}/blender/import_check.py --
                   ${PROJECT_SOURCE_DIR}/tools/blender/lskit_blender.py $<TARGET_FILE:lskit_cli>
                   ${CMAKE_CURRENT_BINARY_DIR}/blender-test
                   ${PROJECT_SOURCE_DIR}/data/scenes/spheres_union.json
                   ${PROJECT_SOURCE_DIR}/data/scenes/bad/negative_radius.json)
  set_tests_properties(Blender.ImportScene PROPERTIES TIMEOUT 300
    ENVIRONMENT "HOME=${CMAKE_CURRENT_BINARY_DIR}/blender-home"
    FIXTURES_REQUIRED lskit_blender_dirs)
  add_test(NAME Blender.MakeDirs COMMAND ${CMAKE_COMMAND} -E make_directory
           ${CMAKE_CURRENT_BINARY_DIR}/blender-test ${CMAKE_CURRENT_BINARY_DIR}/blender-home)
  set_tests_properties(Blender.MakeDirs PROPERTIES FIXTURES_SETUP lskit_blender_dirs)
else()
  add_test(NAME Blender.ImportScene COMMAND ${CMAKE_COMMAND} -E echo "blender is not installed (Debian: apt-get install blender): the add-on test is skipped")
  set_tests_properties(Blender.ImportScene PROPERTIES SKIP_REGULAR_EXPRESSION "is not installed")
endif()
