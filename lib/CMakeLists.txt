file(GLOB LSKIT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
file(GLOB LSKIT_HEADERS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/include/lskit/*.h)
add_library(lskit STATIC ${LSKIT_SOURCES} ${LSKIT_HEADERS})
add_library(lskit::lskit ALIAS lskit)
target_include_directories(lskit PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:include>)
target_compile_definitions(lskit PUBLIC GLM_FORCE_CXX17 PRIVATE LSKIT_VERSION="${PROJECT_VERSION}")
target_link_libraries(lskit
  PUBLIC OpenVDB::openvdb TBB::tbb glm::glm
  PRIVATE nlohmann_json::nlohmann_json PNG::PNG Freetype::Freetype lskit_flags)
