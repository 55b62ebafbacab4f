# The paper's setting (scenarios/paper.yaml) as a car engineer would ship it (docs/results.md):
# alpha follows the pedal gain, the accelerometer is filtered like the pedal, the ULM estimate is
# held through gear shifts, and every controller drives the pedals through the same actuation layer.
extends: paper
name: car
description: LPV+ULM with gain-following alpha, filtered acceleration, shift hold and a production actuation layer
ulm:
  # alpha = ratio * 100 b/m (m/s^2 per full pedal) for the pedal gain b in use (throttle or brake,
  # per gear through the gain tables): the ULM loop gain b/(m alpha) = 1/ratio = 0.5 everywhere.
  # The fixed alpha = 5 of paper.yaml gave 0.34 in top gear and ~2 in first gear (the launch surge).
  alpha_gain_ratio: 2.0
  filter:
    kind: lag
    tau: 0.1
    acceleration: true     # a_m and a_ref through the same G as the pedal (paper eq. 18 construction)
  # Delta_hat is held while the TCU flags a shift (the torque interruption is not a disturbance)
  # and then ramped back onto the live estimate over 0.3 s (no step of u_ULM). Holding on after
  # the flag keeps the pedal up through a kick-down's surge and then drops it into the brake.
  shift_hold_s: 0.0
  shift_release_s: 0.3
  # The ULM's pedal model: G's two pedal inputs pass through the identified actuator lags first
  # (throttle / brake apart), and the synthesis model has the nominal T in their place. Without it
  # a fast pedal cut through a throttle slower than G reads as a surplus of acceleration and is cut
  # further (kick-down, tip-out, brake blip, upshift). The price: the ULM loop, modelling the
  # actuator lag, is slower, and tracks less tightly (docs/method.md §3).
  pedal_model: identified
design:
  # The LPV matrices (every LPV controller alike) take a rise of the scheduled pedal gain b at
  # once and a fall through a 1 s lag: unfiltered they jump 2-3x when the pedal changes side,
  # and with u_LPV cancelling the flat-road feedforward on a -5 % grade that jump makes a
  # throttle/brake limit cycle. The lag slows the LPV baselines' flat-road tracking a little.
  gain_schedule_tau_s: 1.0
synthesis:
  # Clarabel's iterative refinement on in the full-LMI solves (the base configs/default.yaml's
  # "no_refinement" is about 1.3-2x faster on paper.yaml, gamma within 0.04 %, another verified
  # realisation; benchmarks/bench_car_synthesis.py measures both here).
  solver_preset: exact
simulation:
  actuation:
    enabled: true
    command_tau: 0.03      # s, command filter (most noise is already filtered inside the ULM, by G)
    brake_on_pct: 5.0      # coasting band: demands in (-5 %, 0) coast ...
    brake_off_pct: 1.5     # ... and the brake, once on, releases above -1.5 %
    throttle_on_pct: 3.0   # throttle engages above 3 % and releases below 1 %
    throttle_off_pct: 1.0
    throttle_rate_up: 200.0   # %/s
    throttle_rate_down: 300.0
    brake_rate_up: 200.0
    brake_rate_down: 300.0
    # Tip-out interlock: no brake within 0.3 s of the throttle's release (the engine's drive torque
    # turning into drag); the car coasts meanwhile. Without it short brake blips follow a tip-out
    # at an upshift. It acts on every controller alike (the iPI baseline loses most by it).
    tip_out_brake_delay_s: 0.3
tune_baseline:
  # LPV+ULM here uses about a third of the baselines' pedal activity (11.6 %/s on the tuning runs),
  # so a cap at its own activity leaves every baseline point above the cap. Each baseline gets its least-MAE point up to three times
  # LPV+ULM's activity instead (docs/results.md gives the uncapped points too).
  pedal_cap_ratio: 3.0
  # alpha follows the pedal gain (alpha_gain_ratio): ulm.alpha is not read, so no effort curve over it
  ulm_alphas: []
