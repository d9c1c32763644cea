# gwsim::core — plain domain types (Volume, Mask, TriangleMesh, Centerline), errors, file helpers.
file(GLOB GWSIM_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(gwsim_core ${GWSIM_CORE_SOURCES})
add_library(gwsim::core ALIAS gwsim_core)
target_include_directories(gwsim_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(gwsim_core PUBLIC Eigen3::Eigen PRIVATE ZLIB::ZLIB gwsim_warnings)
