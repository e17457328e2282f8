# Image -> floor mapping models. libsvm comes from Debian's libsvm-dev (no CMake config).
find_path(LIBSVM_INCLUDE_DIR svm.h PATH_SUFFIXES libsvm REQUIRED)
find_library(LIBSVM_LIBRARY NAMES svm REQUIRED)
add_library(svm UNKNOWN IMPORTED)
set_target_properties(svm PROPERTIES IMPORTED_LOCATION "${LIBSVM_LIBRARY}" INTERFACE_INCLUDE_DIRECTORIES "${LIBSVM_INCLUDE_DIR}")
vitrine_add_module(mapping DEPS vitrine_core ${OpenCV_LIBS} Eigen3::Eigen nlohmann_json::nlohmann_json svm)
