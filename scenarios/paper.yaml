# The paper's setting (Fényes et al., "LPV-Based Control Design using an
# Error-Based Ultra-Local Model", §4): random reference velocity profiles,
# alpha = 5, nominal model of §2.1 (mass, aerodynamic drag, first-order actuator).
extends: default
name: paper
description: LPV+ULM against LPV-only on seeded random speed profiles (paper §4)
seed: 20250101
ulm:
  # alpha in the paper's units as far as they can be inferred: m/s^2 per *full* pedal (the paper
  # plots the pedal normalised to 1, Fig. 7); inside the law this is 0.05 (m/s^2) per % pedal.
  # Assumption: the paper's alpha = 5 refers to that normalised pedal.
  alpha: 5.0
  form: feedforward
  filter:
    kind: lag
    tau: 0.1
simulation:
  random:
    count: 10
    duration_s: 120
    v_min: 5
    v_max: 30
  controllers: [lpv_ulm, lpv_only]
compare:
  # the headline is against baselines tuned for themselves (ulmlpv tune-baseline);
  # lpv_only_untuned is LPV-only with LPV+ULM's weights, kept as a labelled row
  tuned_baselines: true
  baselines: [lpv_only, lpv_ff, lpv_2dof, ip, lpv_only_untuned]
tune_baseline:
  # W_z1 = (0.5 s + k)/(s + k/100) for each k, widened and refined until each baseline's k is
  # interior (k = 32 is added); W_z2 = 0.01 and the pole region fixed (docs/results.md shows the
  # tuning over them as well); least MAE with pedal activity within LPV+ULM's own
  # (pedal_cap: null) on 5 tuning profiles from seed 424242 (not the evaluation seed)
  controllers: [lpv_only, lpv_ff, lpv_2dof]
  z1_corner: [0.5, 2, 8, 16]
  z2_level: [0.01]
  pedal_cap: null
  runs: 5
  seed: 424242
  ulm_alphas: [8, 12]
robustness:
  # compare --robustness: only the truth plant changes; nominal model and controllers stay
  runs: 10
  cases:
    payload_400kg: {payload_kg: 400}
    uphill_5pct: {grade_pct: 5}
    downhill_5pct: {grade_pct: -5}
    grade_step_6pct: {grade_step: {at_s: 60, to_pct: 6}}
    wet_road_mu_0.5: {mu: 0.5}
    brake_fade_40pct: {brake_fade: 0.6}
    accel_noise_x3: {accel_noise_std: 0.15}
    accel_bias_0.2: {accel_bias: 0.2}
    other_preset_bmw_m8: {preset: bmw_m8}
