# SPDX-License-Identifier: Apache-2.0
# The Python package lskit: the pure-Python scene objects (lskit/*.py) and the compiled module
# lskit._lskit (src/lskit_module.cpp, pybind11), assembled in build/python/lskit so that
# `PYTHONPATH=build/python python3 -c "import lskit"` works from the build tree.
set(LSKIT_PYTHON_SOURCES
  lskit/__init__.py
  lskit/profiles.py
  lskit/shapes.py)
set(LSKIT_PYTHON_DIR ${PROJECT_BINARY_DIR}/python/lskit)

pybind11_add_module(lskit_python MODULE NO_EXTRAS src/lskit_module.cpp)
set_target_properties(lskit_python PROPERTIES OUTPUT_NAME _lskit LIBRARY_OUTPUT_DIRECTORY ${LSKIT_PYTHON_DIR})
target_link_libraries(lskit_python PRIVATE lskit_render lskit_io lskit_core lskit_flags)
set_target_properties(lskit_python PROPERTIES POSITION_INDEPENDENT_CODE ON)
# Default symbol visibility, not pybind11's hidden preset: OpenVDB's header-defined template
# statics (Tree::sTreeTypeName, the grid registry's entries …) must be the one copy libopenvdb.so
# shares with its clients (GCC makes them unique symbols), as in the lskit program. Hidden in the
# module they became a second private copy, and the interpreter's exit freed memory the other copy
# owned ("free(): invalid pointer").
set_target_properties(lskit_python PROPERTIES CXX_VISIBILITY_PRESET default VISIBILITY_INLINES_HIDDEN OFF)
lskit_use_pch(lskit_python)

# The .py files are copied (not configured) whenever they change.
set(_lskit_py_outputs)
foreach(f ${LSKIT_PYTHON_SOURCES})
  add_custom_command(OUTPUT ${PROJECT_BINARY_DIR}/python/${f}
    COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/${f} ${PROJECT_BINARY_DIR}/python/${f}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${f} COMMENT "Copying python/${f}")
  list(APPEND _lskit_py_outputs ${PROJECT_BINARY_DIR}/python/${f})
endforeach()
add_custom_target(lskit_python_files ALL DEPENDS ${_lskit_py_outputs})
add_dependencies(lskit_python lskit_python_files)

# Installed where the prefix's python3 looks: PREFIX/lib/python3.X/dist-packages on Debian (whose
# python3 reads dist-packages), site-packages elsewhere. Override with LSKIT_PYTHON_INSTALL_DIR.
execute_process(COMMAND ${Python3_EXECUTABLE} -c
  "import sys; print('lib/python%d.%d/%s' % (sys.version_info[0], sys.version_info[1], 'dist-packages' if any(p.endswith('dist-packages') for p in sys.path) else 'site-packages'))"
  OUTPUT_VARIABLE _lskit_py_dir OUTPUT_STRIP_TRAILING_WHITESPACE)
set(LSKIT_PYTHON_INSTALL_DIR ${_lskit_py_dir} CACHE STRING "Where `cmake --install` puts the Python package lskit (relative to the prefix)")
install(TARGETS lskit_python LIBRARY DESTINATION ${LSKIT_PYTHON_INSTALL_DIR}/lskit)
install(FILES ${LSKIT_PYTHON_SOURCES} DESTINATION ${LSKIT_PYTHON_INSTALL_DIR}/lskit)
