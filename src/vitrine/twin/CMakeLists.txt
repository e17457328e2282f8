vitrine_add_module(twin DEPS vitrine_core vitrine_detect vitrine_pose vitrine_mapping vitrine_synth ${OpenCV_LIBS} Eigen3::Eigen nlohmann_json::nlohmann_json)
