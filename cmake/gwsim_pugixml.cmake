# pugixml (libpugixml-dev): a real XML parser for VTK XML PolyData (.vtp).
find_package(pugixml REQUIRED)
