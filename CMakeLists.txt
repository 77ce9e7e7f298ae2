# SPDX-License-Identifier: Apache-2.0
cmake_minimum_required(VERSION 3.18)
project(lskit VERSION 0.2.0 LANGUAGES CXX)

option(LSKIT_BUILD_TESTS "Build the GoogleTest suite" ON)
option(LSKIT_BUILD_BENCH "Build the benchmark programs" ON)
option(LSKIT_STRICT "Treat warnings as errors" OFF)
option(LSKIT_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(LSKIT_FUZZ "Build the libFuzzer targets in fuzz/ (clang only; see docs/fuzzing.md)" OFF)
option(LSKIT_PCH "Precompile the OpenVDB/TBB headers once and reuse them in every lskit target" ON)
option(LSKIT_UNITY_BUILD "Compile the library, CLI and test sources in a few batches (unity build): faster fresh builds, slower edits of one file" ON)
option(LSKIT_CCACHE "Use ccache as the compiler launcher when it is installed" ON)
set(LSKIT_TEST_OPTIMIZE "-O1" CACHE STRING "Optimization flag for the test sources in Release builds (the libraries keep -O3); empty: the build type's")

# The Python module (python/): on by default when pybind11 and the system python3 (with its
# development headers) are found. A Python extension is a shared object, so with the module on every
# lskit target is compiled position-independent (-fPIC, through lskit_flags, so that the shared
# precompiled header and every target agree): one compile of each source serves the CLI, the tests,
# the installed libraries and the module. -fPIC changes no arithmetic (the files lskit writes are the
# same bytes).
# Debian's /usr/bin/python3 is preferred over a python3 earlier on PATH (pyenv): numpy, pyopenvdb and
# Blender's Python are the system one's.
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python3 3.8 QUIET COMPONENTS Interpreter Development.Module)
set(_lskit_python_default OFF)
if(Python3_FOUND)
  set(PYBIND11_FINDPYTHON OFF)
  set(PYTHON_EXECUTABLE ${Python3_EXECUTABLE})
  find_package(pybind11 2.6 CONFIG QUIET)
  if(pybind11_FOUND)
    set(_lskit_python_default ON)
  endif()
endif()
option(LSKIT_PYTHON "Build the Python module lskit (pybind11) into build/python" ${_lskit_python_default})
if(LSKIT_PYTHON AND NOT _lskit_python_default)
  message(FATAL_ERROR "LSKIT_PYTHON needs pybind11 (Debian pybind11-dev) and the python3 development files (python3-dev)")
endif()

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

# ccache where it is installed (and no launcher was chosen): repeated builds of unchanged sources
# are cache hits. PCH compiles are only cached with these sloppiness settings (ccache manual,
# "Precompiled headers"). CCACHE_DISABLE=1 in the environment turns it off for one build.
if(LSKIT_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  find_program(LSKIT_CCACHE_PROGRAM ccache)
  if(LSKIT_CCACHE_PROGRAM)
    set(CMAKE_CXX_COMPILER_LAUNCHER ${CMAKE_COMMAND} -E env CCACHE_SLOPPINESS=pch_defines,time_macros
        ${LSKIT_CCACHE_PROGRAM})
  endif()
endif()

# OpenVDB's own CMake module, shipped by libopenvdb-dev under the multiarch cmake/OpenVDB folder.
if(CMAKE_LIBRARY_ARCHITECTURE)
  list(APPEND CMAKE_MODULE_PATH "/usr/lib/${CMAKE_LIBRARY_ARCHITECTURE}/cmake/OpenVDB")
endif()
file(GLOB _lskit_ovdb_modules "/usr/lib/*/cmake/OpenVDB")
list(APPEND CMAKE_MODULE_PATH ${_lskit_ovdb_modules})

# Imath's CMake package (Debian libimath-dev, found by FindOpenVDB) also exports the Python binding
# Imath::PyImath_Python3_11, whose library only the separate python3-imath package installs, so
# importing the targets prints "The imported target Imath::PyImath_Python3_11 references the file
# ... but this file does not exist" (a STATUS message) on every configure. Harmless: neither lskit
# nor OpenVDB links PyImath (OpenVDB uses Imath::Imath). lskit_find_imath_quietly() imports Imath
# first with STATUS messages muted; FindOpenVDB's own find_package(Imath) then finds the targets
# already defined and checks nothing again. The installed lskitConfig.cmake does the same.
include(cmake/lskitFindImathQuietly.cmake)
lskit_find_imath_quietly()
find_package(OpenVDB REQUIRED COMPONENTS openvdb)
find_package(TBB REQUIRED)
find_package(glm REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(PNG REQUIRED)
find_package(Freetype REQUIRED)
find_package(Fontconfig REQUIRED)
find_package(Threads REQUIRED)
# MPI (Debian's libopenmpi-dev, openmpi-bin) for `mpirun -np N lskit build`: optional; only the
# CLI's tools/lskit/mpi_world.cpp (target lskit_cli_mpi) includes or links it.
# FindMPI's C component needs the C language (the C API is what mpi_world.cpp calls, from C++).
include(CheckLanguage)
check_language(C)
if(CMAKE_C_COMPILER)
  enable_language(C)
  find_package(MPI QUIET COMPONENTS C)
endif()
option(LSKIT_MPI "Build lskit build's MPI path (mpirun -np N lskit build; needs MPI, e.g. libopenmpi-dev)" ${MPI_C_FOUND})
if(LSKIT_MPI AND NOT MPI_C_FOUND)
  message(FATAL_ERROR "LSKIT_MPI needs an MPI implementation with its C bindings (Debian: libopenmpi-dev openmpi-bin)")
endif()

# jemalloc (Debian's libjemalloc-dev) as the lskit executable's malloc, with transparent huge
# pages: a build touches most of its memory once, and 2 MiB pages cut its page faults ~14×
# (tools/lskit/allocator.cpp). Optional: without it the CLI runs on the system's malloc.
# Off with the sanitizers, which bring their own allocator.
find_package(PkgConfig QUIET)
if(PKG_CONFIG_FOUND)
  pkg_check_modules(JEMALLOC QUIET IMPORTED_TARGET jemalloc)
endif()
if(JEMALLOC_FOUND AND NOT LSKIT_SANITIZE)
  set(_lskit_jemalloc_default ON)
else()
  set(_lskit_jemalloc_default OFF)
endif()
option(LSKIT_JEMALLOC "Link the lskit executable with jemalloc and transparent huge pages (libjemalloc-dev)" ${_lskit_jemalloc_default})
if(LSKIT_JEMALLOC AND NOT JEMALLOC_FOUND)
  message(FATAL_ERROR "LSKIT_JEMALLOC needs jemalloc's pkg-config file (Debian: libjemalloc-dev)")
endif()

# Flags for lskit's own targets only.
add_library(lskit_flags INTERFACE)
target_compile_options(lskit_flags INTERFACE -Wall -Wextra -ffp-contract=off -fno-math-errno)
if(LSKIT_PYTHON)
  target_compile_options(lskit_flags INTERFACE -fPIC)
endif()
if(LSKIT_STRICT)
  target_compile_options(lskit_flags INTERFACE -Werror)
endif()
if(LSKIT_SANITIZE)
  target_compile_options(lskit_flags INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer)
  target_link_options(lskit_flags INTERFACE -fsanitize=address,undefined)
endif()

if(LSKIT_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "LSKIT_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
  endif()
  target_compile_options(lskit_flags INTERFACE -fsanitize=fuzzer-no-link)
endif()

include(GNUInstallDirs)

# One precompiled header for every lskit target: OpenVDB's core and the TBB headers, which most
# translation units include and which take most of their compile time. It is built once (by the
# object library lskit_pch, with the same flags as every lskit target) and reused with REUSE_FROM;
# -Winvalid-pch says so if a target's flags ever stop matching (GCC then reads the headers instead,
# which is slower but still correct). lskit_use_pch(target) opts a target in.
if(LSKIT_PCH)
  # Written once (not on every configure, which would recompile it).
  if(NOT EXISTS ${PROJECT_BINARY_DIR}/lskit_pch.cpp)
    file(WRITE ${PROJECT_BINARY_DIR}/lskit_pch.cpp "// The translation unit that builds lskit's shared precompiled header.\n")
  endif()
  add_library(lskit_pch OBJECT ${PROJECT_BINARY_DIR}/lskit_pch.cpp)
  target_link_libraries(lskit_pch PRIVATE OpenVDB::openvdb TBB::tbb glm::glm lskit_flags)
  target_compile_definitions(lskit_pch PRIVATE GLM_FORCE_CXX17)
  target_compile_options(lskit_pch PRIVATE -Winvalid-pch)
  set(LSKIT_PCH_HEADERS
    <openvdb/openvdb.h> <openvdb/tools/Prune.h> <openvdb/tools/Interpolation.h> <openvdb/tree/LeafManager.h>
    <tbb/blocked_range.h> <tbb/parallel_for.h> <tbb/parallel_reduce.h>
    <algorithm> <cmath> <functional> <memory> <string> <vector>)
  target_precompile_headers(lskit_pch PRIVATE ${LSKIT_PCH_HEADERS})
endif()
function(lskit_use_pch target)
  if(LSKIT_PCH)
    target_precompile_headers(${target} REUSE_FROM lskit_pch)
    target_compile_options(${target} PRIVATE -Winvalid-pch)
  endif()
endfunction()

# lskit_unity_groups(target DIR dir GROUPS "name: file file ..." ...): with LSKIT_UNITY_BUILD, the
# files of each group (dir/file + SUFFIX, default .cpp) are compiled as one translation unit, so
# the headers and template instantiations they share are compiled once per group instead of once
# per file; a file in no group is compiled on its own. The files of a group share one translation
# unit, so their file-local names (anonymous namespaces, statics) must not collide: the build
# says so if they do.
function(lskit_unity_groups target)
  cmake_parse_arguments(U "" "DIR;SUFFIX" "GROUPS" ${ARGN})
  if(NOT LSKIT_UNITY_BUILD)
    return()
  endif()
  if(NOT DEFINED U_SUFFIX)
    set(U_SUFFIX .cpp)
  endif()
  set_target_properties(${target} PROPERTIES UNITY_BUILD ON UNITY_BUILD_MODE GROUP)
  foreach(group ${U_GROUPS})
    string(REGEX MATCH "^[a-z_]+" name "${group}")
    string(REGEX REPLACE "^[a-z_]+: *" "" files "${group}")
    separate_arguments(files)
    foreach(f ${files})
      set_source_files_properties(${U_DIR}${f}${U_SUFFIX} TARGET_DIRECTORY ${target}
        PROPERTIES UNITY_GROUP ${target}_${name})
    endforeach()
  endforeach()
endfunction()

add_subdirectory(lib)
add_subdirectory(tools)
if(LSKIT_PYTHON)
  add_subdirectory(python)
endif()

# Install and export: `cmake --install build --prefix P` puts the headers in P/include/lskit, the
# three static libraries in P/lib, the lskit program in P/bin and the CMake package in
# P/lib/cmake/lskit (targets lskit::core, lskit::io, lskit::render and lskit::lskit = all three),
# so that `find_package(lskit 0.2 CONFIG REQUIRED)` works; plus pkg-config files lskit-core.pc
# and lskit.pc.
include(CMakePackageConfigHelpers)
set(LSKIT_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/lskit)
install(TARGETS lskit_core lskit_io lskit_render lskit_all EXPORT lskitTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(FILES ${LSKIT_PUBLIC_HEADERS_ABS} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/lskit)
install(TARGETS lskit_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(EXPORT lskitTargets NAMESPACE lskit:: DESTINATION ${LSKIT_CMAKE_DIR})
configure_package_config_file(cmake/lskitConfig.cmake.in ${PROJECT_BINARY_DIR}/lskitConfig.cmake
  INSTALL_DESTINATION ${LSKIT_CMAKE_DIR})
# 0.x: a new minor version may break the API, so 0.2 accepts 0.2.* only.
write_basic_package_version_file(${PROJECT_BINARY_DIR}/lskitConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/lskitConfig.cmake ${PROJECT_BINARY_DIR}/lskitConfigVersion.cmake
  cmake/lskitFindImathQuietly.cmake DESTINATION ${LSKIT_CMAKE_DIR})
file(RELATIVE_PATH LSKIT_PC_TO_PREFIX "/p/${CMAKE_INSTALL_LIBDIR}/pkgconfig" "/p")
foreach(pc lskit-core lskit)
  configure_file(cmake/${pc}.pc.in ${PROJECT_BINARY_DIR}/${pc}.pc @ONLY)
  install(FILES ${PROJECT_BINARY_DIR}/${pc}.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
endforeach()
if(LSKIT_FUZZ)
  add_subdirectory(fuzz)
endif()
if(LSKIT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
