# SPDX-License-Identifier: Apache-2.0
# lskit_find_imath_quietly(): find_package(Imath CONFIG QUIET) with STATUS messages muted, so that
# Debian's ImathTargets.cmake does not print its "Imath::PyImath_Python3_11 references the file ...
# but this file does not exist" notice (the Python binding lskit and OpenVDB never link; see the
# top-level CMakeLists.txt). Warnings and errors still show. Safe to call when Imath is absent.
macro(lskit_find_imath_quietly)
  if(NOT TARGET Imath::Imath)
    set(_lskit_saved_log_level "${CMAKE_MESSAGE_LOG_LEVEL}")
    set(CMAKE_MESSAGE_LOG_LEVEL NOTICE)
    find_package(Imath CONFIG QUIET)
    set(CMAKE_MESSAGE_LOG_LEVEL "${_lskit_saved_log_level}")
    unset(_lskit_saved_log_level)
  endif()
endmacro()
