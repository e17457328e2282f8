vitrine_add_module(eval DEPS vitrine_core ${OpenCV_LIBS} TEST_DEPS vitrine_stereo)
