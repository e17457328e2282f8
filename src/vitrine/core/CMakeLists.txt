# yaml-cpp reads the untrusted YAML files (calibrations here, class and S-ELAS parameter files in
# detect/stereo): OpenCV's FileStorage parser crashes or hangs on malformed text.
find_package(yaml-cpp REQUIRED)
vitrine_add_module(core DEPS ${OpenCV_LIBS} Eigen3::Eigen spdlog::spdlog fmt::fmt nlohmann_json::nlohmann_json Threads::Threads yaml-cpp)
