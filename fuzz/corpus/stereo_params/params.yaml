preset: middlebury
disp_max: 128
support_threshold: 0.9
adaptive_mean: 1
