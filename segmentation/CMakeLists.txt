# gwsim::segmentation — CT/MR readers and writers, lumen segmentation, synthetic phantoms.
file(GLOB GWSIM_SEG_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(gwsim_segmentation ${GWSIM_SEG_SOURCES})
add_library(gwsim::segmentation ALIAS gwsim_segmentation)
target_include_directories(gwsim_segmentation PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
find_package(Threads REQUIRED)
target_link_libraries(gwsim_segmentation
  PUBLIC gwsim::core
  PRIVATE Threads::Threads
  PRIVATE ${OpenCV_LIBS} gwsim_gdcm ZLIB::ZLIB nlohmann_json::nlohmann_json gwsim_warnings)
target_include_directories(gwsim_segmentation SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
