# Shared defaults every scenario can `extends: default`.
# Units: SI unless the key says otherwise; pedal in percent, signed (+ throttle, - brake).
vehicle:
  preset: sedan
  payload_kg: 0
  sensors:
    speed_noise_std: 0.02     # m/s
    accel_noise_std: 0.05     # m/s^2
    speed_quantum: 0.01       # m/s
    accel_quantum: 0.01       # m/s^2
    delay_s: 0.01             # s
  road:
    grade_pct: 0.0
    wind_mps: 0.0
    mu: 1.0
nominal:
  source: identify
  gain_kind: secant
synthesis:
  # The vehicle designs' choice over the library's defaults (1.003, exact; ulmlpv/defaults.py):
  # a 2 % back-off from the optimum for a better-conditioned controller, and the two full-LMI
  # solves without Clarabel's iterative refinement, about 1.3-2x faster (gamma within 0.04 %;
  # a solve that stops numerically is retried with it). docs/method.md, section 6.
  gamma_backoff: 1.02
  solver_preset: no_refinement
simulation:
  plant_dt: 0.001
  controller_dt: 0.01
compare:
  runs: 20
  bootstrap:
    resamples: 2000
    confidence: 0.95
