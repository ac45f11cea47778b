# The emulated ballscrew stage (ballscrew_sim), parameters by their ROS names, SI units.
# Table 1 of Maeda & Sato (2008) first, then what the paper leaves open (our calibrated
# choices, justified in docs/physics.md). These are the node's own defaults: loading this
# file changes nothing; copy it and edit to emulate another stage. Physical parameters
# take effect at the next stage/reset.
#   ./scripts/graph.py up --params my_stage.yaml
#   ros2 launch nctf_bringup stage.launch.py stage_params:=my_stage.yaml
ballscrew_sim:
  ros__parameters:
    # --- Table 1 ----------------------------------------------------------------------
    km_nm_per_a: 0.172                    # Km, motor torque constant: 0.172 N m/A
    table_mass_kg: 3.57                   # M, table mass: 3.57 kg
    inertia_kgm2: 1.81e-4                 # J, motor + coupling + screw: 1.81e-4 kg m^2
    viscous_nms_per_rad: 9.7e-4           # Csd, viscous friction: 0.00097 N m s/rad
    nut_stiffness_n_per_m: 8.3e+5         # Kn, screw/nut spring: 8.3e5 N/m
    nut_damping_ns_per_m: 1700.0          # Cn, screw/nut damper: 1700 N s/m
    screw_ratio_m_per_rad: 3.183098861837907e-4  # lead 2 mm/rev: 2e-3/(2 pi) m/rad
    current_limit_a: 6.0                  # amplifier current limit: 6 A
    voltage_limit_v: 45.0                 # amplifier voltage limit: 45 V
    back_emf_v_s_per_rad: 0.086           # motor back EMF constant: 0.086 V s/rad
    travel_min_m: 0.0                     # travel range 55 mm: 0 ...
    travel_max_m: 0.055                   # ... 55 mm (leaving it is an end-stop fault)
    sample_period_s: 2.0e-4               # T, controller sampling: 5 kHz
    laser_resolution_m: 1.24e-9           # laser interferometer resolution: 1.24 nm
    friction:
      coulomb_nm: 0.046                   # Tfmax, Coulomb friction on the screw: 0.046 N m
      # --- the friction law (LuGre; the paper gives only Tfmax and Csd) -------------------
      static_ratio: 1.1                   # Ts/Tc, stiction over Coulomb
      stribeck_rad_s: 3.0                 # Stribeck velocity on the screw (rad/s)
      sigma0_nm_per_rad: 10.0             # bristle (pre-sliding) stiffness (N m/rad)
      sigma1_nms_per_rad: 0.085           # bristle micro-damping (N m s/rad)
    # --- not in the paper: our calibrated choices (docs/physics.md) ---------------------
    winding_resistance_ohm: 2.0           # motor winding resistance (ohm)
    laser_noise_std_m: 7.0e-10            # laser noise before quantisation: ~5 nm p-p
    encoder_counts_per_rev: 10000         # motor encoder, 2500 lines x4
    delay_samples: 1                      # computation delay: command k applied from k+1
    substeps: 30                          # integration sub-steps per sample
    # --- the emulator --------------------------------------------------------------------
    time_mode: lockstep                   # lockstep (deterministic) or realtime (5 kHz)
    seed: 0                               # laser noise seed
    initial_position_m: 0.01              # table position at start-up (m)
    friction_condition: cold              # cold, warm or tfmax_<N m> (Section 6)
    warm_up_energy_j: 300.0               # friction energy that warms by 1-1/e (J); 0 off
    watchdog_samples: 50                  # realtime: samples without a command -> 0 A
    clock_every: 5                        # /clock every 5 samples (1 kHz)
    publish_truth: true                   # publish stage/truth every sample
    truth_every: 1                        # stage/truth every sample (1)
    stats_every: 500                      # stage/timing every 500 samples
    lockstep_resend_s: 0.5                # lockstep: resend a waiting sample after 0.5 s
    stream_depth: 5000                    # stage/state, stage/truth history (1 s); start-up
