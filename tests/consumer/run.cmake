# SPDX-License-Identifier: Apache-2.0
# ctest Install.ConsumerProject: installs the lskit build BUILD_DIR into a fresh prefix under
# WORK_DIR, configures and builds tests/consumer against it with find_package(lskit 0.2 CONFIG),
# runs the program, and checks that it (linking lskit::core only) pulls in none of the render
# layer's libraries (libpng, FreeType, fontconfig). Also checks the installed files.
# cmake -DBUILD_DIR=... -DSOURCE_DIR=... -DWORK_DIR=... [-DGENERATOR=...] -P run.cmake
foreach(v BUILD_DIR SOURCE_DIR WORK_DIR)
  if(NOT DEFINED ${v})
    message(FATAL_ERROR "run.cmake needs -D${v}=...")
  endif()
endforeach()
if(NOT GENERATOR)
  set(GENERATOR Ninja)
endif()

function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    string(REPLACE ";" " " cmd "${ARGN}")
    message(FATAL_ERROR "failed (${rc}): ${cmd}\n${out}\n${err}")
  endif()
  set(run_out "${out}${err}" PARENT_SCOPE)
endfunction()

file(REMOVE_RECURSE ${WORK_DIR})
set(prefix ${WORK_DIR}/prefix)
run(${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${prefix})

# What the package must contain.
file(GLOB_RECURSE config_files ${prefix}/*/lskitConfig.cmake ${prefix}/*/lskitConfigVersion.cmake)
list(LENGTH config_files n)
if(NOT n EQUAL 2)
  message(FATAL_ERROR "expected lskitConfig.cmake and lskitConfigVersion.cmake under ${prefix}, found: ${config_files}")
endif()
foreach(f include/lskit/scene.h include/lskit/build.h include/lskit/vdb_io.h include/lskit/image.h bin/lskit)
  if(NOT EXISTS ${prefix}/${f})
    message(FATAL_ERROR "not installed: ${prefix}/${f}")
  endif()
endforeach()
file(GLOB_RECURSE libs ${prefix}/*liblskit_core.a ${prefix}/*liblskit_io.a ${prefix}/*liblskit_render.a)
list(LENGTH libs n)
if(NOT n EQUAL 3)
  message(FATAL_ERROR "expected the three lskit libraries under ${prefix}, found: ${libs}")
endif()
# No private header, no source.
file(GLOB_RECURSE stray ${prefix}/include/*kernel* ${prefix}/include/*.inc ${prefix}/include/*.cpp)
if(stray)
  message(FATAL_ERROR "private files installed: ${stray}")
endif()
# The exported lskit::core target names no render-layer library.
file(GLOB targets_file ${prefix}/*/cmake/lskit/lskitTargets.cmake ${prefix}/*/*/cmake/lskit/lskitTargets.cmake)
file(READ ${targets_file} targets_text)
string(REGEX MATCH "set_target_properties\\(lskit::core PROPERTIES[^)]*\\)" core_props "${targets_text}")
if(NOT core_props)
  message(FATAL_ERROR "no lskit::core in ${targets_file}")
endif()
if(core_props MATCHES "PNG|png|Freetype|freetype|Fontconfig|fontconfig")
  message(FATAL_ERROR "lskit::core links a render-layer library:\n${core_props}")
endif()

# The consumer: configure, build, run.
set(cfg ${CMAKE_COMMAND} -S ${SOURCE_DIR}/tests/consumer -B ${WORK_DIR}/build -G ${GENERATOR}
    -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH=${prefix})
if(CXX_COMPILER)
  list(APPEND cfg -DCMAKE_CXX_COMPILER=${CXX_COMPILER})
endif()
run(${cfg})
if(run_out MATCHES "does not exist")
  message(FATAL_ERROR "configuring the consumer printed a missing-file notice:\n${run_out}")
endif()
run(${CMAKE_COMMAND} --build ${WORK_DIR}/build)
run(${WORK_DIR}/build/app)
message(STATUS "${run_out}")
run(ldd ${WORK_DIR}/build/app)
if(run_out MATCHES "libpng|libfreetype|libfontconfig")
  message(FATAL_ERROR "a program linking lskit::core only depends on a render-layer library:\n${run_out}")
endif()
# A wrong version is refused.
execute_process(COMMAND ${CMAKE_COMMAND} -S ${SOURCE_DIR}/tests/consumer/version_check -B ${WORK_DIR}/build-version
                -G ${GENERATOR} -DCMAKE_PREFIX_PATH=${prefix} RESULT_VARIABLE rc OUTPUT_QUIET ERROR_QUIET)
if(rc EQUAL 0)
  message(FATAL_ERROR "find_package(lskit 0.1 EXACT) accepted lskit 0.2")
endif()
file(REMOVE_RECURSE ${WORK_DIR})
