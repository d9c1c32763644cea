# nlohmann-json (nlohmann-json3-dev): summaries, sidecars, centerline JSON, Slicer markups.
find_package(nlohmann_json 3.10 REQUIRED)
