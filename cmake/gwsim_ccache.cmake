# ccache when present. It only hits across clones with CCACHE_BASEDIR set to the
# repository root (tools/quickstart sets it), since paths are part of the hash.
find_program(GWSIM_CCACHE ccache)
if(GWSIM_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_C_COMPILER_LAUNCHER ${GWSIM_CCACHE})
  set(CMAKE_CXX_COMPILER_LAUNCHER ${GWSIM_CCACHE})
  message(STATUS "gwsim: using ccache ${GWSIM_CCACHE}")
endif()
