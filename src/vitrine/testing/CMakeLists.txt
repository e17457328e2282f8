# Helpers shared by every module's tests (not part of the product).
add_library(vitrine_testing STATIC test_utils.cc)
target_include_directories(vitrine_testing PUBLIC "${CMAKE_SOURCE_DIR}/src")
target_link_libraries(vitrine_testing PUBLIC vitrine_core GTest::gtest)
target_compile_definitions(vitrine_testing PRIVATE VITRINE_SHARED_DATA_DEFAULT="${VITRINE_SHARED_DATA_DIR}")
