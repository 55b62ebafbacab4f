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
