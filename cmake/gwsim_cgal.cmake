# CGAL 5.5 (libcgal-dev), header-only. Only geometry/src includes it; CGAL never
# appears in a public header. ImageIO is asked for because Mesh_3's image domains use it.
find_package(CGAL 5.4 REQUIRED COMPONENTS ImageIO)
include(CGAL_Eigen3_support)
