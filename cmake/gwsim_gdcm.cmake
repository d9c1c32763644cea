# GDCM 3 (libgdcm-dev): DICOM series.
find_package(GDCM REQUIRED)
add_library(gwsim_gdcm INTERFACE)
target_include_directories(gwsim_gdcm SYSTEM INTERFACE ${GDCM_INCLUDE_DIRS})
target_link_libraries(gwsim_gdcm INTERFACE gdcmMSFF gdcmDSED gdcmCommon)
