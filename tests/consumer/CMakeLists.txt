# SPDX-License-Identifier: Apache-2.0
# A program outside the lskit tree that uses an installed lskit the way the README says
# ("Using lskit from C++"). Configured, built and run by the ctest Install.ConsumerProject
# (tests/consumer/run.cmake) against `cmake --install` of the build being tested.
cmake_minimum_required(VERSION 3.18)
project(lskit_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(lskit 0.2 CONFIG REQUIRED)

add_executable(app main.cpp)
target_link_libraries(app lskit::core)
target_compile_definitions(app PRIVATE LSKIT_EXPECTED_VERSION="lskit ${lskit_VERSION}")
