# SPDX-License-Identifier: Apache-2.0
# Must fail to configure: the installed lskit is 0.2, not 0.1 (run.cmake checks that it does).
cmake_minimum_required(VERSION 3.18)
project(lskit_version_check LANGUAGES CXX)
find_package(lskit 0.1 CONFIG REQUIRED)
