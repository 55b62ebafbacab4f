# scenarios/car.yaml through the grid method (docs/method.md §6): the same weights, generalised plant,
# pole region and gain-following alpha, the LPV controllers synthesised by hinfsyn_grid with a
# parameter-dependent Lyapunov matrix instead of one quadratic Lyapunov function on the box.
#
# Scheduling box (b, P_d), as the polytopic design: with ulm.alpha_gain_ratio alpha = r b/m follows
# the pedal gain, so 1/alpha is not a third parameter.
# * P_d (the speed) changes at most a few m/s^2: |dP_d/dt| <= 4 m/s^2, and X is affine in P_d/40.
# * b (the pedal-to-force gain) jumps at every throttle/brake switch (another gain table): its rate is
#   unbounded, so it stays out of the Lyapunov basis (its rate never enters the LMIs); Y is constant,
#   so the controller needs no rate at run time.
extends: car
name: grid
description: car.yaml with the LPV controllers from the grid method (rate-bounded speed, arbitrarily fast pedal gain)
synthesis:
  method: grid
  grid:
    points: {b: 2, P_d: 3}
    basis: [P_d]
    rate_bounds: {P_d: 4.0}
    constant: "Y"
    table_factor: 2        # run-time table 3 x 5 (b, P_d), checked at its points and midpoints
    dense_factor: 3
compare:
  tuned_baselines: false
  baselines: [lpv_only]
ulm:
  # without car.yaml's pedal model (the grid and polytopic designs compared on the simpler ULM)
  pedal_model: none
simulation:
  controllers: [lpv_ulm, lpv_only]
  # and without its tip-out interlock
  actuation:
    tip_out_brake_delay_s: 0.0
