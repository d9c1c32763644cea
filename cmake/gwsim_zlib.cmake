# zlib (zlib1g-dev): compressed MetaImage / NRRD / NIfTI / VTP data.
find_package(ZLIB REQUIRED)
