# BMW M8 (4.4 L twin-turbo V8, 8-speed automatic, xDrive), from the ROADVIEW
# vehicle-dynamics parameter file (shared data/vehicle-params/roadview_bmw_m8.yaml,
# MIT, (c) 2024 ROADVIEW Project). [Y] = value from that file, [P] = published figure,
# [E] = engineering estimate where the file has no usable value. See SOURCES.md.
name: bmw_m8
description: "BMW M8 (ROADVIEW parameter set): 4.4 L V8 750 Nm, 8-speed automatic, AWD 40:60, 2074 kg"
published:
  zero_to_100_s: 3.3          # [P] BMW figure, M8 Coupe (Competition: 3.2 s)
  zero_to_100_band_s: [3.0, 4.0]   # wider up: measured mass 2074 kg, no launch control
  top_speed_kmh: 250          # [P] electronically limited
  top_speed_band_kmh: [244, 251]
body:
  mass_kg: 2074.4             # [Y] measured
  payload_kg: 0
  wheelbase_m: 2.827          # [Y] lf 1.331 + lr 1.496
  front_static_share: 0.5292  # [Y] lr / (lf + lr)
  cg_height_m: 0.50           # [E] not in the file
  speed_limiter_kmh: 250      # [P]
aero:
  c_d: 0.33                   # [Y]
  area_m2: 2.25               # [Y]
  rho_air: 1.2                # [Y]
rolling:
  crr0: 0.012                 # [E] the file's 0.08 is a torque factor (N·m per N), not a crr
  crr2_s2pm2: 1.5e-6          # [E]
engine:
  idle_rpm: 710               # [Y]
  rev_limit_rpm: 7324         # [Y] maximum_rpm
  rev_limit_band_rpm: 150
  inertia_kgm2: 0.30          # [E] the file's 1.2 (#OPTIMIZE) is implausibly high for crank + pump
  torque_lag_s: 0.20          # [E] twin-turbo response
  idle_gain_nm_per_rads: 4.0
  idle_torque_max_nm: 160.0
  full_load:                  # [Y] w_table / torque_max
    rpm:       [600, 1821, 5837, 6835, 7324]
    torque_nm: [290, 750, 750, 640, 516]
  friction:                   # [E] 4.4 L V8 closed-throttle motoring torque
    c0_nm: 40.0
    c1_nm_per_rads: 0.05
    c2_nm_per_rads2: 6.0e-5
  pedal_map:                  # [E]
    pedal_pct: [0, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100]
    rpm: [1000, 7000]
    fraction:
      - [0.0, 0.0]
      - [0.12, 0.10]
      - [0.22, 0.20]
      - [0.32, 0.30]
      - [0.42, 0.40]
      - [0.52, 0.50]
      - [0.62, 0.61]
      - [0.72, 0.71]
      - [0.82, 0.81]
      - [0.91, 0.91]
      - [1.0, 1.0]
torque_converter:
  # [Y] torque ratio 2.5 at stall, 1.3 at SR 0.23, lock-up/coupling at SR 0.92; the file's
  # 0.95 above SR 0.92 is replaced by 1.0 (driveline losses sit in the efficiency).
  speed_ratio:    [0.0, 0.23, 0.5, 0.7, 0.8, 0.86, 0.92, 0.96, 1.0]
  torque_ratio:   [2.5, 1.3, 1.15, 1.06, 1.02, 1.0, 1.0, 1.0, 1.0]
  capacity_shape: [1.0, 0.98, 0.93, 0.85, 0.75, 0.64, 0.46, 0.26, 0.0]   # [E]
  stall_rpm: 2600             # [E] the file's "factor" table has no stated units
  stall_torque_nm: 600
  overrun_factor: 1.0
  turbine_inertia_kgm2: 0.08  # [E]
  lockup:
    min_gear: 2
    on_kmh: 20
    off_kmh: 15
    capacity_nm: 1500
    slip_rads: 10.0
    engage_s: 0.5
    release_s: 0.05
gearbox:
  ratios: [5.0, 3.2, 2.143, 1.720, 1.313, 1.0, 0.823, 0.64]   # [Y] BMW technical data
  inertia_kgm2: 0.10          # [Y] gearbox inertia
  spin_loss_c0_nm: 6.0        # [E]
  spin_loss_c1_nm_per_rads: 0.03
  shift_time_s: 0.25          # [E] M Steptronic
  torque_dip: 0.6 
  min_interval_s: 1.0         # [E] the file's MIN_GEAR_CHANGE_INTERVAL 200 has no unit
  tcu_pedal_lag_s: 0.25
  schedule:
    # [E] The file's part-throttle tables are inconsistent (3->4 at 2000 rpm lands at 1605 rpm,
    # below the 4th-gear down-shift of 2000 rpm: it hunts), so the lines are re-drawn; the
    # full-pedal up-shift 6500 rpm is the file's 100 % row.
    pedal_pct:     [0, 10, 25, 50, 75, 90, 100]
    upshift_rpm:   [1400, 1500, 1800, 2500, 3800, 5500, 6500]
    downshift_rpm: [850, 900, 1050, 1450, 2200, 3300, 4000]
driveline:
  final_drive: 3.154          # [Y]
  efficiency: 0.95            # [Y] (the file's SOURCES note says 0.75; the file reads 0.95)
  propshaft_inertia_kgm2: 0.9 # [Y] driveshaft_inertia
  front_drive_share: 0.4      # [E] xDrive is rear-biased and variable; fixed 40:60
brakes:
  max_torque_nm: 17500        # [Y] max_braking_torque
  front_share: 0.60           # [Y] brake_bias 0.30/0.20 per wheel
  dead_time_s: 0.03           # [E]
  lag_s: 0.08                 # [E]
  pedal_map:
    pedal_pct: [0, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100]
    pressure_frac: [0.0, 0.02, 0.06, 0.11, 0.17, 0.25, 0.34, 0.45, 0.60, 0.78, 1.0]
  abs_margin: 0.97
  standstill_rads: 0.05       # smoothing of Coulomb brake friction (rad/s)
tyre:                         # 275/35 ZR20 front, 285/35 ZR20 rear
  radius_m: 0.352             # [Y] mean of dynamic radii 0.35025 / 0.35375
  mu: 1.1                     # [Y] peak_friction
  B: 15.38                    # [Y] slip_stiffness 22 = B C D -> B = 22 / (1.3 * 1.1)
  C: 1.3                      # [Y] shape_factor
  E: 0.0                      # [E]
  wheel_inertia_kgm2: 1.75    # [Y] mean of 1.5 (front) / 2.0 (rear)
  low_speed_ms: 0.5
sensors:
  speed_noise_std: 0.02
  accel_noise_std: 0.05
  speed_quantum: 0.01
  accel_quantum: 0.01
  delay_s: 0.01
