# One test executable per test file: tests/<module>/<file>_test.cpp -> gwsim_<module>_<file>_test.
set(GWSIM_TEST_LIBS_core gwsim::core)
set(GWSIM_TEST_LIBS_segmentation gwsim::segmentation nlohmann_json::nlohmann_json)
set(GWSIM_TEST_LIBS_geometry gwsim::geometry gwsim::segmentation nlohmann_json::nlohmann_json)
set(GWSIM_TEST_LIBS_navigation gwsim::navigation gwsim::render gwsim::geometry gwsim::segmentation nlohmann_json::nlohmann_json)
set(GWSIM_TEST_LIBS_relax gwsim::relax gwsim::selection gwsim::navigation gwsim::geometry gwsim::segmentation nlohmann_json::nlohmann_json)
set(GWSIM_TEST_LIBS_render gwsim::render gwsim::geometry gwsim::segmentation nlohmann_json::nlohmann_json)
set(GWSIM_TEST_LIBS_selection gwsim::selection gwsim::navigation gwsim::geometry gwsim::segmentation nlohmann_json::nlohmann_json)
set(GWSIM_TEST_LIBS_viewer gwsim::viewer gwsim::render gwsim::navigation gwsim::geometry gwsim::segmentation nlohmann_json::nlohmann_json)
set(GWSIM_TEST_LIBS_app gwsim::geometry gwsim::segmentation gwsim::viewer nlohmann_json::nlohmann_json)

add_library(gwsim_test_support INTERFACE)
target_include_directories(gwsim_test_support INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/support)

foreach(module core segmentation geometry render navigation relax selection viewer app)
  file(GLOB _tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/*_test.cpp)
  foreach(_src ${_tests})
    get_filename_component(_name ${_src} NAME_WE)
    gwsim_add_test(gwsim_${module}_${_name} SOURCES ${_src}
                   LIBS ${GWSIM_TEST_LIBS_${module}} gwsim_test_support)
    if(module STREQUAL "app")
      # The program's own tests run the built binary.
      add_dependencies(gwsim_${module}_${_name} gwsim)
      target_compile_definitions(gwsim_${module}_${_name} PRIVATE GWSIM_BINARY="$<TARGET_FILE:gwsim>")
    endif()
  endforeach()
endforeach()

# IPOPT is only the independent reference of the relax tests (never linked into gwsim::relax).
if(TARGET gwsim_relax_relax_ipopt_test)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)
  target_link_libraries(gwsim_relax_relax_ipopt_test PRIVATE PkgConfig::IPOPT)
endif()

# The KKT system is internal to gwsim::relax: its test reaches the header and CHOLMOD directly.
if(TARGET gwsim_relax_kkt_system_test)
  target_include_directories(gwsim_relax_kkt_system_test PRIVATE ${PROJECT_SOURCE_DIR}/relax/src)
  target_link_libraries(gwsim_relax_kkt_system_test PRIVATE gwsim_cholmod)
endif()
