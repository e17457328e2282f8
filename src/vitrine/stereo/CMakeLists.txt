vitrine_add_module(stereo DEPS vitrine_core ${OpenCV_LIBS})
