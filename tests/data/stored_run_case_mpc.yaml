mapping:
  friction:
    dry: 0.8
    wet: 0.4
    snow: 0.2
  weather:
    clear: 1.0
    heavy_rain: 0.5
    dense_fog: 0.5
  time_of_day:
    day: 1.0
    night: 0.5
  illumination:
    none: 0.0
    partial: 0.5
    strong: 1.0
envelope:
  response_time_lon_s: 0.5
  response_accel_mps2: 1.5
  lead_max_brake_mps2: 6.0
  max_brake_mps2: 8.0
  margin_base_m: 5.0
  margin_headway_s: 1.5
  margin_exponent: 0.5
  standstill_gap_m: 3.0
  friction_margin: 0.85
  response_time_lat_s: 0.3
  wheelbase_m: 2.875
  vehicle_length_m: 4.7
  vehicle_width_m: 1.9
  gravity_mps2: 9.81
  braking_floor_mps2: 0.1
  lateral_response_floor_mps2: 0.1
  anticipation_braking_share: 0.8
  limit_braking_to_lead: true
  smoothing:
    speed_mps: 0.0
    trig: 0.0
    accel_mps2: 0.0
vehicle:
  mass_kg: 1500.0
  yaw_inertia_kgm2: 2600.0
  cg_to_front_axle_m: 1.3
  cg_to_rear_axle_m: 1.575
  cg_height_m: 0.55
  length_m: 4.7
  width_m: 1.9
  wheel_radius_m: 0.33
  wheel_inertia_kgm2: 1.2
  drive_front_share: 0.55
  brake_front_share: null
  accel_time_constant_s: 0.2
  steer_time_constant_s: 0.05
  steer_rate_max_radps: 0.7
  steer_max_rad: 0.5
  accel_max_mps2: 4.0
  brake_max_mps2: 10.0
  top_speed_mps: 60.0
  traction_control: true
  abs_enabled: false
  traction_slip_threshold: 0.08
  abs_peak_fraction: 1.0
  slip_control_band: 0.05
  slip_speed_floor_mps: 3.0
  kinematic_blend_speed_mps: 0.2
  kinematic_blend_width_mps: 0.05
  tyre:
    p_cx1: 1.6411
    p_ex1: 0.46403
    p_kx1: 22.303
    p_hx1: 0.0012297
    p_vx1: -8.8098e-06
    r_bx1: 13.276
    r_bx2: -13.778
    r_cx1: 1.2568
    r_ex1: 0.65225
    r_hx1: 0.0050722
    p_cy1: 1.3507
    p_ey1: -0.0074722
    p_ky1: -21.92
    r_by1: 7.1433
    r_by2: 9.1916
    r_by3: -0.027856
    r_cy1: 1.0719
    r_ey1: -0.27572
    r_hy1: 5.7448e-06
    r_vy1: -0.027825
    r_vy4: 12.12
    r_vy5: 1.9
    r_vy6: -10.704
road:
  friction:
    dry: 0.8
    wet: 0.4
    snow: 0.2
loop:
  control_period_s: 0.05
  plant_dt_s: 0.001
  start_s_m: 10.0
  start_gap_m: 30.0
  preview_horizon_m: 300.0
  preview_step_m: 5.0
  timeout_factor: 3.0
  failure_overrun_s: 3.0
  offset_jitter_m: 0.05
  spacing_jitter_m: 1.0
  gap_noise_m: 0.1
  offset_noise_m: 0.01
  heading_noise_rad: 0.002
  speed_noise_mps: 0.05
context:
  backend: classifier
  period_s: 2.0
  realtime: false
  staleness_limit_s: 6.0
  answer_timeout_s: 30.0
  oracle_latency_s: 0.0
  oracle_lookahead_m: 0.0
  classifier_latency_s: 0.02
  safeguard:
    enabled: true
    relax_confirmations: 2
    relax_min_confidence: 0.0
    confirm_first_answer: false
  friction_estimate:
    enabled: false
    confidence: 0.95
    model_error: 0.01
    min_force: 0.1
    error_correlation_s: 0.5
    drift_per_sqrt_m: 0.01
    min_speed_mps: 5.0
    speed_noise_mps: 0.02
    wheel_speed_noise_radps: 0.02
    yaw_rate_noise_radps: 0.002
    side_slip_noise_rad: 0.005
    imu_noise_mps2: 0.05
  surrogate:
    road_surface_accuracy: 0.9943
    weather_accuracy: 0.9981
    time_of_day_accuracy: 1.0
    illumination_accuracy: 0.9905
    latency_mean_s: 1.24
    latency_std_s: 0.1
    latency_min_s: 0.2
    confidence: 0.9
    error_mode: uniform
  classifier_weights: null
  openai:
    base_url: http://127.0.0.1:8000/v1
    model: qwen3-vl-8b
    api_key_env: OPENAI_API_KEY
    timeout_s: 10.0
    max_retries: 2
    retry_backoff_s: 0.5
    structured_output: json_schema
    image_size:
    - 1280
    - 720
    max_tokens: 96
    latency_s: 1.24
  transformers:
    model: Qwen/Qwen3-VL-8B-Instruct
    adapter: null
    decoding: constrained
    device: auto
    dtype: auto
    max_pixels: 921600
    image_size:
    - 1280
    - 720
    max_new_tokens: 96
    local_files_only: false
    latency_s: 1.18
controller:
  name: case-mpc
  mpc:
    horizon_steps: 20
    step_s: 0.2
    nominal_friction: 0.8
    nominal_observability: 1.0
    corner_share: 0.7
    path_demand_tolerance: 0.05
    accel_min_mps2: -8.0
    accel_max_mps2: 3.0
    steer_max_rad: 0.5
    jerk_max_mps3: 10.0
    steer_rate_max_radps: 0.5
    accel_lag_s: 0.2
    standstill_spacing_m: 5.0
    time_headway_s: 1.2
    follow_range_m: 80.0
    solver: fatrop
    max_iterations: 30
    qp_max_iterations: 15
    qp_mode: speed
    rti_circle_weight_cap: 0.0
    tolerance: 0.0001
    mu_init: 0.01
    time_budget_s: 0.05
    solve_time_limit_s: 1.0
    enforce_time_budget: false
    rti_backup: true
    braking_floor_mps2: 0.5
    compile_mode: auto
    anticipation: true
    smoothing:
      speed_mps: 0.5
      trig: 0.02
      accel_mps2: 0.5
    weights:
      lateral_offset: 20.0
      heading_error: 5.0
      speed: 0.5
      spacing: 0.1
      accel: 0.5
      steer: 5.0
      accel_rate: 2.0
      steer_rate: 200.0
      corner_quadratic: 100.0
      corner_linear: 1000.0
      path_demand: 1000.0
      slack_linear: 1000.0
      slack_quadratic: 100.0
      terminal: 1.0
  pure_pursuit:
    wheelbase_m: 2.875
    lookahead_time_s: 0.8
    min_lookahead_m: 5.0
    speed_gain_per_s: 1.0
    speed_integral_gain_per_s2: 0.1
    accel_min_mps2: -8.0
    accel_max_mps2: 3.0
    steer_max_rad: 0.5
    standstill_gap_m: 5.0
    time_gap_s: 1.5
    gap_gain_per_s: 0.3
  vlm_mpc:
    horizon_steps: 20
    step_s: 0.2
    standstill_m: 4.2
    min_headway_s: 1.0
    accel_min_mps2: -3.0
    accel_max_mps2: 2.5
    accel_rate_weight: 1.0
    accel_lag_s: 0.2
    slack_weight: 10000.0
    follow_range_m: 120.0
    table:
      clear_day:
        speed_weight: 1.0
        accel_weight: 1.0
        headway_weight: 0.5
        speed_factor: 1.0
        headway_s: 2.6
      adverse_weather:
        speed_weight: 1.0
        accel_weight: 1.0
        headway_weight: 0.5
        speed_factor: 0.95
        headway_s: 2.8
      night:
        speed_weight: 1.0
        accel_weight: 1.0
        headway_weight: 0.5
        speed_factor: 1.0
        headway_s: 2.7
    steering:
      wheelbase_m: 2.875
      lookahead_time_s: 0.8
      min_lookahead_m: 5.0
      speed_gain_per_s: 1.0
      speed_integral_gain_per_s2: 0.1
      accel_min_mps2: -8.0
      accel_max_mps2: 3.0
      steer_max_rad: 0.5
      standstill_gap_m: 5.0
      time_gap_s: 1.5
      gap_gain_per_s: 0.3
