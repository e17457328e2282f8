find_package(Boost REQUIRED)
vitrine_add_module(detect DEPS vitrine_core vitrine_eval ${OpenCV_LIBS} nlohmann_json::nlohmann_json Boost::boost)
# The shipped model (data/models/) is found from the source tree unless VITRINE_MODEL_DIR is set.
target_compile_definitions(vitrine_detect PRIVATE VITRINE_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
if(TARGET vitrine_detect_test)
  target_compile_definitions(vitrine_detect_test PRIVATE VITRINE_TEST_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
endif()
