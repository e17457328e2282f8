disp_min: -5
disp_max: 1e300
foo: [1, 2]
preset: nope
