# GoogleTest (libgtest-dev) with gtest_discover_tests.
find_package(GTest REQUIRED)
include(GoogleTest)
# gwsim_add_test(<name> SOURCES ... LIBS ...): one test executable, its cases discovered by ctest.
function(gwsim_add_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest_main gwsim_warnings)
  target_compile_definitions(${name} PRIVATE
    GWSIM_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data"
    GWSIM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)
endfunction()
