vitrine_add_module(calib DEPS vitrine_core ${OpenCV_LIBS})
