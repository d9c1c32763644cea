# CLI11 (libcli11-dev): the gwsim command line.
find_package(CLI11 2 REQUIRED)
