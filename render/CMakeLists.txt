# gwsim::render — headless OpenGL 4.5 core through EGL (Mesa): a GL context, PNG renders of
# vessels, centerlines and wires. The only module that links EGL/GL, besides navigation's GL
# collision backend which uses its context.
file(GLOB GWSIM_RENDER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
if(GWSIM_RENDER_SOURCES)
  add_library(gwsim_render ${GWSIM_RENDER_SOURCES})
  target_link_libraries(gwsim_render PRIVATE gwsim_egl ${OpenCV_LIBS} gwsim_warnings)
  target_include_directories(gwsim_render SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
  set(_vis PUBLIC)
else()
  add_library(gwsim_render INTERFACE)
  set(_vis INTERFACE)
endif()
add_library(gwsim::render ALIAS gwsim_render)
target_include_directories(gwsim_render ${_vis} ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(gwsim_render ${_vis} gwsim::core)
