# Open3D (Debian libopen3d-dev exports Open3D::Open3D) is the reference the tests and
# benchmarks compare against, and runs the Poisson reconstruction; its headers stay inside
# .cc files (they are heavy).
find_package(Open3D REQUIRED)
# Draco (Debian libdraco-dev: draco-config.cmake exporting draco::draco) compresses glTF meshes
# (KHR_draco_mesh_compression); only gltf_io.cc and its test include it.
find_package(draco REQUIRED CONFIG)
vitrine_add_module(cloud DEPS vitrine_core ${OpenCV_LIBS} Eigen3::Eigen Open3D::Open3D)
target_link_libraries(vitrine_cloud PRIVATE draco::draco)
if(TARGET vitrine_cloud_test)
  # The test decodes the Draco stream back with Draco's own decoder.
  target_link_libraries(vitrine_cloud_test PRIVATE draco::draco)
  # The glTF test runs the Khronos validator installed in tools/gltf-validator (npm).
  target_compile_definitions(vitrine_cloud_test PRIVATE VITRINE_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
endif()
# The normal search is one hot loop nest: -O3 (unrolling, vectorising), sqrt without errno.
set_source_files_properties(normals.cc PROPERTIES COMPILE_OPTIONS "-O3;-fno-math-errno")
# The map update kernels (back-projection into runs, run insertion) likewise.
set_source_files_properties(voxel_map.cc backproject.cc PROPERTIES COMPILE_OPTIONS "-O3;-fno-math-errno")
# voxel_map_scene_test.cc renders a walk-through with the synth module, when it is built.
if(TARGET vitrine_cloud_test AND TARGET vitrine_synth)
  target_link_libraries(vitrine_cloud_test PRIVATE vitrine_synth)
  target_compile_definitions(vitrine_cloud_test PRIVATE VITRINE_TEST_WITH_SYNTH)
endif()
