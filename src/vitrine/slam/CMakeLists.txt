# Ceres (Debian libceres-dev) runs bundle adjustment, pose-only optimisation and the pose
# graph; its headers stay inside bundle_adjustment.cc.
find_package(Ceres REQUIRED)
vitrine_add_module(slam DEPS vitrine_core vitrine_calib vitrine_stereo vitrine_cloud vitrine_eval ${OpenCV_LIBS} Eigen3::Eigen nlohmann_json::nlohmann_json
                   TEST_DEPS vitrine_synth)
target_link_libraries(vitrine_slam PRIVATE Ceres::ceres)
if(TARGET vitrine_slam_test)
  target_link_libraries(vitrine_slam_test PRIVATE Ceres::ceres)
endif()
