# gwsim::navigation — the multibody wire, collision detection (EGL orthographic camera and an
# exact CPU test), collision cancellation and angular propagation.
file(GLOB GWSIM_NAV_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
if(GWSIM_NAV_SOURCES)
  add_library(gwsim_navigation ${GWSIM_NAV_SOURCES})
  target_link_libraries(gwsim_navigation PRIVATE nlohmann_json::nlohmann_json gwsim_warnings)
  # The GL collision backend (src/gl_collision.cpp) calls OpenGL directly in gwsim::render's context.
  target_link_libraries(gwsim_navigation PRIVATE gwsim_egl)
  set(_vis PUBLIC)
else()
  add_library(gwsim_navigation INTERFACE)
  set(_vis INTERFACE)
endif()
add_library(gwsim::navigation ALIAS gwsim_navigation)
target_include_directories(gwsim_navigation ${_vis} ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(gwsim_navigation ${_vis} gwsim::core gwsim::geometry gwsim::render)
