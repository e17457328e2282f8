vitrine_add_module(core DEPS ${OpenCV_LIBS} Eigen3::Eigen spdlog::spdlog fmt::fmt nlohmann_json::nlohmann_json Threads::Threads)
