# vitrine_add_module(<name> [DEPS targets...] [TEST_DEPS targets...])
#
# Builds library vitrine_<name> from every src/vitrine/<name>/*.cc that is not a
# *_test.cc, and one test binary vitrine_<name>_test from the *_test.cc files.
# Files are globbed with CONFIGURE_DEPENDS so adding a file needs no CMake edit.
function(vitrine_add_module name)
  cmake_parse_arguments(ARG "" "" "DEPS;TEST_DEPS" ${ARGN})
  set(dir "${CMAKE_CURRENT_SOURCE_DIR}")
  file(GLOB all_sources CONFIGURE_DEPENDS "${dir}/*.cc")
  file(GLOB test_sources CONFIGURE_DEPENDS "${dir}/*_test.cc")
  set(lib_sources ${all_sources})
  if(test_sources)
    list(REMOVE_ITEM lib_sources ${test_sources})
  endif()
  set(target vitrine_${name})
  if(lib_sources)
    add_library(${target} STATIC ${lib_sources})
    target_include_directories(${target} PUBLIC "${CMAKE_SOURCE_DIR}/src")
    target_link_libraries(${target} PUBLIC ${ARG_DEPS})
  else()
    add_library(${target} INTERFACE)
    target_include_directories(${target} INTERFACE "${CMAKE_SOURCE_DIR}/src")
    target_link_libraries(${target} INTERFACE ${ARG_DEPS})
  endif()
  add_library(vitrine::${name} ALIAS ${target})

  if(VITRINE_BUILD_TESTS AND test_sources)
    add_executable(${target}_test ${test_sources})
    target_link_libraries(${target}_test PRIVATE ${target} vitrine_testing ${ARG_TEST_DEPS} GTest::gtest GTest::gtest_main)
    gtest_discover_tests(${target}_test
      DISCOVERY_MODE PRE_TEST
      # Open3D's OpenMP threads spin while waiting; on 2 shared cores that starves the test itself.
      # One variable per property: gtest_discover_tests splits a list value, so a second variable in
      # ENVIRONMENT never reached the tests.
      PROPERTIES ENVIRONMENT "VITRINE_SHARED_DATA=${VITRINE_SHARED_DATA_DIR}"
                 ENVIRONMENT_MODIFICATION "OMP_WAIT_POLICY=set:passive"
      TEST_PREFIX "${name}.")
  endif()
endfunction()
