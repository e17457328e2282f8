vitrine_add_module(pose DEPS vitrine_core ${OpenCV_LIBS} Eigen3::Eigen nlohmann_json::nlohmann_json)
