# The gwsim command-line program -> build/bin/gwsim.
file(GLOB GWSIM_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(gwsim ${GWSIM_APP_SOURCES})
target_link_libraries(gwsim PRIVATE gwsim::segmentation gwsim::geometry gwsim::render gwsim::navigation gwsim::relax gwsim::selection
                                    CLI11::CLI11 nlohmann_json::nlohmann_json gwsim_warnings)
# gwsim view: the window (GLFW + ImGui are linked by gwsim::viewer only).
target_link_libraries(gwsim PRIVATE gwsim::viewer)
# The shipped wire catalogue is the default of `gwsim select`.
target_compile_definitions(gwsim PRIVATE GWSIM_DEFAULT_CATALOGUE="${PROJECT_SOURCE_DIR}/data/wires.json")
