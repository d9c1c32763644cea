# EGL + OpenGL (Mesa; libegl-dev, libgl-dev). Only the GL backend .cpp files link it.
find_package(OpenGL REQUIRED COMPONENTS EGL OpenGL)
add_library(gwsim_egl INTERFACE)
target_link_libraries(gwsim_egl INTERFACE OpenGL::EGL OpenGL::OpenGL)
