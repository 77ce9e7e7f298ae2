find_package(GTest REQUIRED)
include(GoogleTest)
file(GLOB LSKIT_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
add_executable(lskit_tests ${LSKIT_TEST_SOURCES})
target_link_libraries(lskit_tests PRIVATE lskit::lskit GTest::gtest GTest::gtest_main
  nlohmann_json::nlohmann_json lskit_flags)
target_compile_definitions(lskit_tests PRIVATE
  LSKIT_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  LSKIT_CLI="$<TARGET_FILE:lskit_cli>")
add_dependencies(lskit_tests lskit_cli)
gtest_discover_tests(lskit_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

# The batched quadric kernels are compiled for AVX-512, AVX2 and the baseline, and the widest the
# processor has is used; run their tests (and the quadric rasterizer's) on the narrower ones too.
foreach(isa avx2 base)
  add_test(NAME QuadricBatch.Simd_${isa}
           COMMAND lskit_tests --gtest_filter=QuadricBatch.*:*RasterizeQuadric.*)
  set_tests_properties(QuadricBatch.Simd_${isa} PROPERTIES ENVIRONMENT LSKIT_SIMD=${isa} TIMEOUT 600)
endforeach()

# The example scenes against the published JSON Schema (Debian's python3-jsonschema).
find_program(LSKIT_SYSTEM_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(LSKIT_SYSTEM_PYTHON)
  add_test(NAME SceneSchema.ExamplesValidate
           COMMAND ${LSKIT_SYSTEM_PYTHON} ${PROJECT_SOURCE_DIR}/data/validate_scenes.py)
endif()
