# Visitor studies: MOS questionnaires, Cronbach's alpha, charts. Groups files are YAML (yaml-cpp).
find_package(yaml-cpp REQUIRED)
vitrine_add_module(survey DEPS vitrine_core ${OpenCV_LIBS} nlohmann_json::nlohmann_json yaml-cpp)
if(TARGET vitrine_survey_test)
  # Tests check that the sample data in data/survey/ matches the built-in generator.
  target_compile_definitions(vitrine_survey_test PRIVATE VITRINE_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
endif()
