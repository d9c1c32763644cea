# Eigen 3.4 (libeigen3-dev): used in public headers for Vector3d / Matrix3d.
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
