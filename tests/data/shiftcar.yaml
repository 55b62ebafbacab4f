# The suite's second plant end to end (tests/plants/shiftcar.py): short, few profiles.
# alpha = 20: at the paper's alpha = 5 the pre-check refuses the ULM design for this plant
# (its ULM loop mode sits at -66..-134 rad/s, outside |s| < 50; see the README, "Your own
# plant"); at alpha = 10 it synthesises but the LPV+ULM loop winds up into a throttle/brake
# limit cycle (2.2 switches/s, pedal saturated 73 % of the time).
name: shiftcar-test
vehicle:
  plant: plants.shiftcar:ShiftCar
ulm:
  alpha: 20.0
synthesis:
  gamma_backoff: 1.02
  solver_preset: no_refinement
  grid_points: 3
simulation:
  random:
    count: 1
    duration_s: 40
  controllers: [lpv_ulm, lpv_only]
compare:
  runs: 2
  baselines: [lpv_only, lpv_ff]
  bootstrap:
    resamples: 300
