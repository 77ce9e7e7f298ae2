// SPDX-License-Identifier: Apache-2.0
// Linked with every object of liblskit_core.a (--whole-archive) and nothing of lskit::io or
// lskit::render: the link fails with an undefined reference if any core source uses a function of a
// higher layer. Built and checked by the ctest Layers.CoreLinksAlone (tests/CMakeLists.txt).
int main() { return 0; }
