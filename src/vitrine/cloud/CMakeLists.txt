# Open3D (Debian libopen3d-dev exports Open3D::Open3D) is the reference the tests and
# benchmarks compare against; its headers stay inside .cc files (they are heavy).
find_package(Open3D REQUIRED)
vitrine_add_module(cloud DEPS vitrine_core ${OpenCV_LIBS} Eigen3::Eigen Open3D::Open3D)
if(TARGET vitrine_cloud_test)
  # The glTF test runs the Khronos validator installed in tools/gltf-validator (npm).
  target_compile_definitions(vitrine_cloud_test PRIVATE VITRINE_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
endif()
