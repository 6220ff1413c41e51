# RHex 1.5: the one source of truth for the robot's constants.
#
# Standard ROS 2 parameter file: every node of the suite reads it with
#   --ros-args --params-file config/robot.yaml
# and the pure core (rhex_flip.model.params) loads the same file directly.
# SI units throughout; symbols and tables are those of Saranli, Rizzi and
# Koditschek, "Model-based dynamic self-righting maneuvers for a hexapedal
# robot", IJRR 2004. Sign conventions: docs/CONVENTIONS.md.
/**:
  ros__parameters:
    robot:
      # --- Table II: planar model, kinematic and dynamic parameters -------
      d: 0.25            # [m] half body length (nose N at +d, tail T at -d)
      h: 0.05            # [m] half body height (midline to contact face)
      width: 0.20        # [m] body width (50 x 20 x 15 cm shell, Sec. V)
      leg_offsets: [-0.19, 0.015, 0.22]  # [m] d1 rear, d2 middle, d3 front hip along the midline
      m: 8.5             # [kg] total robot mass (legs included)
      I: 0.144           # [kg m^2] pitch inertia about the COM
      l: 0.17            # [m] leg length, hip axis to toe
      # --- Legs (Sec. V): compliant fibreglass, one per motor -----------
      leg_mass: 0.08     # [kg] per leg (0.48 kg for the six)
      leg_stiffness: 1900.0   # [N/m] radial compliance per leg
      # Damping ratio of a leg's radial spring, referred to the paper's
      # front-leg impact: the robot pivoting on its tail corner lands on the
      # two vertical front legs (Sec. IV-E, Pose I). The paper measures the
      # restitution of that impact as k_r ~ 0.67 (Sec. VI-E, eq. 16) and
      # says it is "primarily a function of the material properties of the
      # front legs". For a linear spring-damper impact the restitution is
      # exp(-pi zeta / sqrt(1 - zeta^2)), so zeta = -ln(0.67) /
      # sqrt(pi^2 + ln^2 0.67) = 0.127. The damping coefficient follows in
      # rhex_flip.model.legs.leg_damping from the effective mass of that
      # impact (~1.8 kg per leg, ~15 N s/m); it is a leg constant after that
      # and the same on every leg and surface. The simulator's legs have it;
      # the online friction fit uses it for the stuck rear leg's spring force.
      # The full simulated collision (test/test_sim_impact.py: passive, hips
      # held, tail free to slide) restitutes less than the ideal spring-mass,
      # more so when slow: gravity preloads the legs through the ~0.1 s
      # compliant contact and the tail slides 1-4 cm. Measured k_r: 0.46 at
      # 3.3 rad/s, 0.53 at 4.2 rad/s, 0.59 at 5.1 rad/s impact pitch rate.
      # (The paper's 0.67 also holds the middle legs' thrust during
      # decompression.)
      leg_damping_ratio: 0.127
      leg_lateral_offset: 0.13  # [m] hip plane offset from the sagittal plane (legs beside the body; 3D sim only)
      # --- Table III: hip motors (Maxon RE118751 + 114473 33:1 gear) ----
      r_d: 0.45          # [ohm] amplifier (drive) resistance
      r_a: 1.65          # [ohm] armature resistance
      K_s: 59.21         # [rad/(V s)] motor speed constant
      K_tau: 0.01763     # [N m/A] motor torque constant
      m_g: 0.03          # [-] gear ratio, leg rev per motor rev (1/33)
      h_g: 0.8           # [-] gear efficiency
      motors_per_pair: 2 # one motor per leg, two legs per planar leg pair
      # Rotor inertia at the motor shaft; the paper is silent. Maxon RE25
      # 20 W data sheet value ~10.5 g cm^2; reflected to the hip it is
      # J_r / m_g^2 ~ 1.2e-3 kg m^2, comparable to the leg's own 7.7e-4.
      rotor_inertia: 1.05e-6   # [kg m^2] at the motor shaft
      # --- Power ----------------------------------------------------------
      v_nominal: 24.0    # [V] nominal battery voltage (Sec. V)
      # Toe: the contact is a sphere of this radius [m] whose far surface is
      # at l from the hip (a straight leg reaches l). The paper is silent;
      # RHex's fibreglass leg ends in a rubber-treaded toe of about 2 cm across.
      toe_radius: 0.01
      # --- Sensors: data-sheet figures (the simulator and the estimators use them)
      # The paper gives no noise figures. Defaults are those of a typical
      # MEMS IMU of the robot's era (2002-2004): an Analog Devices ADXRS-class
      # yaw-rate gyro and an ADXL-class accelerometer. White noise is given as
      # a one-sided density (data-sheet convention), band-limited at the
      # Nyquist frequency: a sample of period dt has sigma = density /
      # sqrt(2 dt) (gyro: 0.014 rad/s at 500 Hz).
      # The constant bias is drawn once per reset (sigma given); the bias
      # random walk adds sigma_walk * sqrt(dt) per sample.
      gyro_noise_density: 8.7e-4      # [rad/s/sqrt(Hz)] 0.05 deg/s/sqrt(Hz)
      gyro_bias_sigma: 0.01           # [rad/s] ~0.6 deg/s residual turn-on bias
      gyro_bias_walk: 1.0e-4          # [rad/s/sqrt(s)] drift of the bias
      accel_noise_density: 2.0e-3     # [m/s^2/sqrt(Hz)] ~200 ug/sqrt(Hz)
      accel_bias_sigma: 0.05          # [m/s^2] ~5 mg
      accel_bias_walk: 5.0e-4         # [m/s^2/sqrt(s)]
      # The accelerometer reports the mean specific force over each sample
      # period (its anti-alias / decimation filter; a point sample would alias
      # the physics step's contact chatter) and saturates at +-accel_range per
      # axis: an ADXL210-class part, +-10 g [m/s^2].
      accel_range: 98.1
      # Hip encoders: a 500-line encoder on the motor (Maxon's HEDS-5540 class
      # for the RE25), read in x4
      # quadrature = 2000 counts per motor revolution, i.e. 2000 / m_g
      # (~66 700) counts per hip revolution, 9.4e-5 rad. Hip velocity is the
      # count difference over the sample period (a 0.047 rad/s step at 500 Hz).
      encoder_counts_per_motor_rev: 2000
      # Battery voltage measurement noise [V] (an ADC of ~10 bits on 0-30 V).
      battery_noise: 0.05
