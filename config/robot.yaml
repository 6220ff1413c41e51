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
