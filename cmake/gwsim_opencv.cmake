# OpenCV 4.6 (libopencv-dev, install with --no-install-recommends): slice stacks, PNG renders.
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs)
