# A small scenario for the test suite: the paper's setting with short, few profiles.
extends: default
name: fast-test
seed: 7
ulm:
  alpha: 5.0
synthesis:
  grid_points: 3
simulation:
  random:
    count: 2
    duration_s: 40
  controllers: [lpv_ulm, lpv_only, lpv_ff]
compare:
  runs: 3
  bootstrap:
    resamples: 500
tune_alpha:
  method: grid
  grid: [5, 10]
  runs: 1
