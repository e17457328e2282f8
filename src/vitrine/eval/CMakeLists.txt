vitrine_add_module(eval DEPS vitrine_core ${OpenCV_LIBS} nlohmann_json::nlohmann_json TEST_DEPS vitrine_stereo)
