# Mid-size petrol sedan: 2.0 L turbocharged 4-cylinder, 8-speed torque-converter automatic,
# rear-wheel drive. A class representative assembled from commonly published figures;
# every figure's basis is in SOURCES.md ([P] published class figure, [E] engineering estimate).
name: sedan
description: "mid-size petrol sedan, 2.0 L turbo I4 135 kW / 300 Nm, 8-speed automatic, RWD, 1545 kg"
published:
  zero_to_100_s: 7.1          # [P] maker figure for this engine/gearbox class
  zero_to_100_band_s: [6.5, 8.0]
  top_speed_kmh: 235          # [P]
  top_speed_band_kmh: [220, 250]
body:
  mass_kg: 1545               # [P] EU kerb mass (incl. 75 kg driver, 90 % fuel)
  payload_kg: 0
  wheelbase_m: 2.851          # [P]
  front_static_share: 0.50    # [P] 50:50 weight distribution claimed for the class
  cg_height_m: 0.52           # [E]
  speed_limiter_kmh: 0        # 0 = none; top speed is power/drag limited
aero:
  c_d: 0.26                   # [P]
  area_m2: 2.22               # [E] 0.85 x width 1.827 m x height 1.44 m
  rho_air: 1.2                # [E] standard air, 20 C
rolling:
  crr0: 0.010                 # [E] modern passenger tyre on asphalt
  crr2_s2pm2: 1.5e-6          # [E] speed term, crr = crr0 + crr2 v^2
engine:
  idle_rpm: 750               # [E]
  rev_limit_rpm: 6800         # [E] fuel cut
  rev_limit_band_rpm: 200
  inertia_kgm2: 0.15          # [E] crank, flywheel/flexplate, converter pump
  torque_lag_s: 0.10          # [E] manifold filling + turbo response
  idle_gain_nm_per_rads: 3.0  # [E]
  idle_torque_max_nm: 90.0    # [E]
  full_load:                  # [P] 300 Nm 1350-4000 rpm, 135 kW 5000-6500 rpm; [E] below 1350 rpm
    rpm:       [700, 1000, 1350, 4000, 5000, 6500, 6800]
    torque_nm: [150, 220, 300, 300, 258, 198, 150]
  friction:                   # [E] closed-throttle motoring torque incl. pumping, ~34 Nm at 1500 rpm
    c0_nm: 28.0
    c1_nm_per_rads: 0.03
    c2_nm_per_rads2: 4.0e-5
  pedal_map:                  # [E] fraction of (full load + friction), degressive
    pedal_pct: [0, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100]
    rpm: [1000, 6000]
    fraction:
      - [0.0, 0.0]
      - [0.15, 0.13]
      - [0.27, 0.25]
      - [0.38, 0.36]
      - [0.48, 0.46]
      - [0.58, 0.56]
      - [0.67, 0.66]
      - [0.76, 0.75]
      - [0.84, 0.84]
      - [0.92, 0.92]
      - [1.0, 1.0]
torque_converter:
  speed_ratio:    [0.0, 0.2, 0.4, 0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 1.0]   # [E] typical curves
  torque_ratio:   [2.0, 1.8, 1.55, 1.3, 1.17, 1.05, 1.0, 1.0, 1.0, 1.0]
  capacity_shape: [1.0, 0.99, 0.97, 0.93, 0.88, 0.78, 0.68, 0.52, 0.30, 0.0]
  stall_rpm: 2400             # [E] with stall_torque_nm -> K-factor ~ 144 rpm/sqrt(Nm)
  stall_torque_nm: 280
  overrun_factor: 1.0         # [E]
  turbine_inertia_kgm2: 0.05  # [E]
  lockup:
    min_gear: 2               # [E]
    on_kmh: 20
    off_kmh: 15
    capacity_nm: 600          # [E] 2x max engine torque
    slip_rads: 10.0           # [E] tanh slip scale
    engage_s: 0.5
    release_s: 0.05
gearbox:
  ratios: [4.714, 3.143, 2.106, 1.667, 1.285, 1.000, 0.839, 0.667]  # [P] ZF 8HP 8-speed ratios
  inertia_kgm2: 0.06          # [E] gearbox input side
  spin_loss_c0_nm: 4.0        # [E] oil pump and drag at the input shaft
  spin_loss_c1_nm_per_rads: 0.02
  shift_time_s: 0.25          # [E]
  torque_dip: 0.5             # [E] torque passed at mid-shift
  min_interval_s: 1.5         # [E]
  tcu_pedal_lag_s: 0.3        # [E] TCU pedal filter
  schedule:                   # [E] engine-speed lines over pedal, all gears
    pedal_pct:     [0, 10, 25, 50, 75, 90, 100]
    upshift_rpm:   [1500, 1600, 1900, 2600, 3800, 5500, 6500]
    downshift_rpm: [950, 1000, 1150, 1500, 2200, 3200, 4200]
driveline:
  final_drive: 2.813          # [E] typical for this class
  efficiency: 0.92            # [E] gearbox + final drive, forward
  propshaft_inertia_kgm2: 0.05
  front_drive_share: 0.0      # RWD
brakes:
  max_torque_nm: 9000         # [E] total at 100 % pedal (1.5x what 1.1 g needs)
  front_share: 0.68           # [E] close to ideal for h/L = 0.18
  dead_time_s: 0.04           # [E] booster + hydraulics
  lag_s: 0.10                 # [E]
  pedal_map:                  # [E] progressive booster characteristic
    pedal_pct: [0, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100]
    pressure_frac: [0.0, 0.03, 0.08, 0.15, 0.23, 0.33, 0.44, 0.56, 0.69, 0.84, 1.0]
  abs_margin: 0.97            # [E] idealised ABS
  standstill_rads: 0.05       # smoothing of Coulomb brake friction (rad/s)
tyre:                         # 225/50 R17
  radius_m: 0.317             # [P] size; [E] dynamic radius 0.97 x free radius
  mu: 1.1                     # [E] peak friction, dry asphalt, summer tyre
  B: 10.0                     # [P] Pacejka's typical dry-tarmac coefficients
  C: 1.9
  E: 0.97
  wheel_inertia_kgm2: 1.0     # [E] per wheel, incl. brake disc
  low_speed_ms: 0.5
sensors:                      # CAN-bus chain, defaults as the scenario schema
  speed_noise_std: 0.02
  accel_noise_std: 0.05
  speed_quantum: 0.01
  accel_quantum: 0.01
  delay_s: 0.01
