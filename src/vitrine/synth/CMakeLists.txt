vitrine_add_module(synth DEPS vitrine_core ${OpenCV_LIBS} Eigen3::Eigen)
