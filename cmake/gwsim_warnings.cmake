# Warnings for gwsim's own targets (not for third-party headers, which come in as SYSTEM).
add_library(gwsim_warnings INTERFACE)
target_compile_options(gwsim_warnings INTERFACE
  $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wpedantic -Wno-unused-parameter>)
