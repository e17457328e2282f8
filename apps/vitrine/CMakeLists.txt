# The one `vitrine` binary. Each cmd_<area>.cc is compiled only when its module exists.
set(app_sources main.cc)
set(app_libs vitrine_core CLI11::CLI11)
file(GLOB cmd_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/cmd_*.cc")
list(APPEND app_sources ${cmd_sources})
foreach(module IN LISTS VITRINE_MODULES)
  if(TARGET vitrine_${module} AND NOT module STREQUAL "testing")
    list(APPEND app_libs vitrine_${module})
  endif()
endforeach()
add_executable(vitrine ${app_sources})
target_link_libraries(vitrine PRIVATE ${app_libs})
set_target_properties(vitrine PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_BINARY_DIR}")

# End-to-end tests of the binary: every command against bad inputs and options (exit code, message,
# untouched outputs, no crash / hang / memory blow-up). One file per area in cli_test/.
if(VITRINE_BUILD_TESTS)
  file(GLOB cli_test_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/cli_test/*.cc")
  add_executable(vitrine_cli_test ${cli_test_sources})
  target_link_libraries(vitrine_cli_test PRIVATE vitrine_testing ${app_libs} GTest::gtest GTest::gtest_main)
  target_compile_definitions(vitrine_cli_test PRIVATE VITRINE_BINARY="$<TARGET_FILE:vitrine>"
                             VITRINE_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  add_dependencies(vitrine_cli_test vitrine)
  gtest_discover_tests(vitrine_cli_test
    DISCOVERY_MODE PRE_TEST
    PROPERTIES ENVIRONMENT "VITRINE_SHARED_DATA=${VITRINE_SHARED_DATA_DIR}"
               ENVIRONMENT_MODIFICATION "OMP_WAIT_POLICY=set:passive"
    TEST_PREFIX "cli.")
endif()
