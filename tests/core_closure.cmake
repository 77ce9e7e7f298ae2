# SPDX-License-Identifier: Apache-2.0
# ctest Layers.CoreLinksAlone: builds lskit_core_closure (every object of liblskit_core.a, linked
# without lskit::io and lskit::render) and checks that it loads none of the render libraries.
# cmake -DBUILD_DIR=... -DPROGRAM=... -P core_closure.cmake
execute_process(COMMAND ${CMAKE_COMMAND} --build ${BUILD_DIR} --target lskit_core_closure
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "lskit::core does not link on its own (a core source uses io or render?):\n${out}\n${err}")
endif()
execute_process(COMMAND ldd ${PROGRAM} RESULT_VARIABLE rc OUTPUT_VARIABLE out)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "ldd ${PROGRAM} failed")
endif()
if(out MATCHES "libpng|libfreetype|libfontconfig")
  message(FATAL_ERROR "lskit::core pulls in a render-layer library:\n${out}")
endif()
execute_process(COMMAND ${PROGRAM} RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "${PROGRAM} exited with ${rc}")
endif()
