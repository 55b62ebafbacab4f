# alpha scheduled through the grid method (issue #17): scenarios/paper.yaml with 1/alpha a third
# scheduling parameter, so one synthesis serves every run-time alpha in ulm.alpha_range.
#
# [2, 20] (the issue's range) has no controller with the 50 rad/s pole disk and one measurement-side
# Lyapunov matrix over the box (the polytopic design's, and this grid design's with Y constant): at
# b = 216 N/% and alpha = 2 the ULM loop's mode is at -53.8 rad/s, controllable / observable only to
# 5e-5 / 6e-6 (PBH), and the pre-check refuses it in seconds. [3, 20] synthesises (grid 2 x 2 x 2, gamma 241,
# the corner alpha = 3, b = 216 has that mode at -45 rad/s) where the polytopic design fails; [5, 20]
# is the range shipped here. 1/alpha is frozen at run time (rate 0), so it need not enter the basis.
extends: paper
name: grid-alpha
description: paper.yaml with alpha scheduled over [5, 20] by the grid method
ulm:
  schedule_alpha: true
  alpha_range: [5.0, 20.0]
synthesis:
  # the README's figures for this file were measured with the synthesis default before 2026-12-15
  solver_preset: exact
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
