vitrine_add_module(twin DEPS vitrine_core vitrine_detect ${OpenCV_LIBS} Eigen3::Eigen nlohmann_json::nlohmann_json)
