# Benchmarks: one executable per bench/*.cpp (Google Benchmark or a JSON-writing program).
find_package(benchmark REQUIRED)
file(GLOB GWSIM_BENCHES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
foreach(_src ${GWSIM_BENCHES})
  get_filename_component(_name ${_src} NAME_WE)
  add_executable(${_name} ${_src})
  target_link_libraries(${_name} PRIVATE gwsim::segmentation gwsim::geometry gwsim::render gwsim::navigation gwsim::relax gwsim::selection
                                         benchmark::benchmark nlohmann_json::nlohmann_json gwsim_warnings)
  target_compile_definitions(${_name} PRIVATE GWSIM_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data"
                                               GWSIM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  set_target_properties(${_name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
endforeach()

# IPOPT: the reference solver of bench_relax only (never linked into gwsim::relax).
if(TARGET bench_relax)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)
  target_link_libraries(bench_relax PRIVATE PkgConfig::IPOPT)
endif()
