# The paper's setting (scenarios/paper.yaml) as a car engineer would ship it (issue #12):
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
  # the flag (0.3 s, the earlier setting) kept the pedal up through a kick-down's surge and then
  # dropped it into the brake (bmw_m8, seed 99: 20 such upshifts against 4).
  shift_hold_s: 0.0
  shift_release_s: 0.3
  # The ULM's pedal model: G's two pedal inputs pass through the identified actuator lags first
  # (throttle / brake apart; bmw_m8 0.21 / 0.12 s, sedan 0.11 / 0.14 s), and the synthesis model has
  # the nominal T in their place. Without it a fast pedal cut through the bmw_m8's slower throttle read
  # as a surplus of acceleration and was cut further: kick-down, tip-out, brake blip, upshift
  # (seed 7: 13 brake applications under 1 s against LPV+FF's 4). Fresh seeds 2026 and 7, both
  # vehicles: every drivability target met; the MAE reduction vs LPV+FF falls from 21-27 % to
  # 16-18 % (the ULM loop, now modelling the actuator lag, is about 2.6x slower; README, issue #12).
  pedal_model: identified
design:
  # The LPV matrices (every LPV controller alike) take a rise of the scheduled pedal gain b at
  # once and a fall through a 1 s lag: unfiltered they jump 2-3x when the pedal changes side,
  # and with u_LPV cancelling the flat-road feedforward on a -5 % grade that jump made LPV+FF's
  # 3 Hz throttle/brake cycle (seed 99: 8 of 10 sedan runs oscillating -> 0; the baselines' flat
  # MAE rises 4-10 %, README).
  gain_schedule_tau_s: 1.0
synthesis:
  # The README's drivability figures (and those of grid.yaml, which extends this file) were
  # measured with the synthesis default before 2026-12-15; "no_refinement" (today's default) is
  # about 1.3-2x faster, gamma within 0.04 %, a different verified realisation.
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
    # turning into drag); the car coasts meanwhile. bmw_m8, seed 99: LPV+ULM's switch excess over
    # LPV+FF was 10-120 ms brake blips of 2-6 % right after a tip-out at an upshift (31 of 96 brake
    # applications), and the kick-down chain's brake came within 0.1-0.3 s of a tip-out.
    # Chosen on seed 99 (0.2 s: 3.25 vs 3.00 switches/min, 2 upshifts braked; 0.3 s: all met).
    # It acts on every controller; it costs the iPI baseline 1.6-1.9x its MAE (README, issue #12).
    tip_out_brake_delay_s: 0.3
