# alpha scheduled through the grid method (docs/method.md §6): scenarios/paper.yaml with 1/alpha a third
# scheduling parameter, so one synthesis serves every run-time alpha in ulm.alpha_range = [2, 20].
#
# The pole disk is 80 rad/s (0.8/h) instead of paper.yaml's 50 (0.5/h): at b = 216 N/% and
# alpha = 2 the ULM loop's own mode sits at -53.8 rad/s and is controllable / observable only to
# 5e-5 / 6e-6 (PBH), so no controller can pull it inside 50 rad/s (the pre-check refuses that
# design in seconds); with the 80 rad/s disk the controller poles stay below |s| h = 0.75.
# X is affine in P_d (|dP_d/dt| <= 4 m/s^2), Y constant (the controller needs no rho_dot); b
# jumps at throttle/brake switches (unbounded rate) and stays out of the basis; 1/alpha is frozen
# at run time (rate 0). A basis with 1/alpha too certifies gamma 0.77 instead of 34 on the design
# grid, but its controller is unstable between the grid points.
extends: paper
name: grid-alpha
description: paper.yaml with alpha scheduled over [2, 20] by the grid method
ulm:
  schedule_alpha: true
  alpha_range: [2.0, 20.0]
synthesis:
  # Clarabel's iterative refinement on in the full-LMI solves
  solver_preset: exact
  pole_region:
    max_modulus: 80.0
  method: grid
  grid:
    points: {b: 2, P_d: 2, inv_alpha: 2}
    basis: [P_d]
    rate_bounds: {P_d: 4.0}
    constant: "Y"
    table_factor: 2
    dense_factor: 2
compare:
  tuned_baselines: false
  baselines: [lpv_only]
simulation:
  controllers: [lpv_ulm, lpv_only]
