# gwsim::selection — guidewire selection: a catalogue of wires run through a patient's vessel
# along a centerline route, relaxed, measured and ranked; sweeps split into shards.
file(GLOB GWSIM_SELECTION_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(gwsim_selection ${GWSIM_SELECTION_SOURCES})
add_library(gwsim::selection ALIAS gwsim_selection)
target_include_directories(gwsim_selection PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(gwsim_selection PUBLIC gwsim::navigation gwsim::relax gwsim::core
                                      PRIVATE nlohmann_json::nlohmann_json Threads::Threads gwsim_warnings)
