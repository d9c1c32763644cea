# gwsim::geometry — mask -> surface (CGAL Mesh_3), surface -> centerline (CGAL MCF skeleton),
# mesh and centerline I/O, spatial queries. CGAL stays in src/: no public header includes it.
file(GLOB GWSIM_GEOM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(gwsim_geometry ${GWSIM_GEOM_SOURCES})
add_library(gwsim::geometry ALIAS gwsim_geometry)
target_include_directories(gwsim_geometry PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(gwsim_geometry
  PUBLIC gwsim::core
  PRIVATE CGAL::CGAL CGAL::CGAL_ImageIO CGAL::Eigen3_support pugixml::pugixml ZLIB::ZLIB
          nlohmann_json::nlohmann_json gwsim_warnings)
