# The museum + twin server: SQLite store, Beast HTTP/WebSocket, REST API, live twin stream.
find_package(SQLite3 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(SODIUM REQUIRED IMPORTED_TARGET libsodium)
find_package(Boost 1.74 REQUIRED)
find_package(yaml-cpp REQUIRED)
vitrine_add_module(server
  DEPS vitrine_core vitrine_twin vitrine_survey SQLite::SQLite3 PkgConfig::SODIUM Boost::boost
       nlohmann_json::nlohmann_json Threads::Threads
  TEST_DEPS yaml-cpp)
if(TARGET vitrine_server_test)
  target_compile_definitions(vitrine_server_test PRIVATE VITRINE_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
endif()
