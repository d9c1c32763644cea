# gwsim::viewer — the interactive simulator (gwsim view): a GL-free session (wire, navigator,
# record / replay, read-outs) and the GLFW + Dear ImGui window drawing with gwsim::render's
# SceneRenderer. The only target that links GLFW and ImGui.
find_package(glfw3 3.3 REQUIRED)
find_package(Freetype REQUIRED)
# Debian libimgui-dev: a static libimgui.a that holds the GLFW and OpenGL3 backends; it needs
# stb (pkg-config "Requires") and FreeType (imgui_freetype, not in its .pc).
find_package(PkgConfig REQUIRED)
pkg_check_modules(GWSIM_IMGUI REQUIRED IMPORTED_TARGET imgui)
find_package(OpenGL REQUIRED COMPONENTS OpenGL)

file(GLOB GWSIM_VIEWER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(gwsim_viewer ${GWSIM_VIEWER_SOURCES})
add_library(gwsim::viewer ALIAS gwsim_viewer)
target_include_directories(gwsim_viewer PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(gwsim_viewer PUBLIC gwsim::render gwsim::selection gwsim::navigation gwsim::relax gwsim::core
                      PRIVATE gwsim::segmentation gwsim::geometry glfw PkgConfig::GWSIM_IMGUI Freetype::Freetype
                              OpenGL::OpenGL ${CMAKE_DL_LIBS} nlohmann_json::nlohmann_json gwsim_warnings)
