vitrine_add_module(pose DEPS vitrine_core ${OpenCV_LIBS} Eigen3::Eigen)
