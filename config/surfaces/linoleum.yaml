# Linoleum floor: the paper's main test surface (Sec. VI).
# Per-surface values only; robot constants live in config/robot.yaml.
/**:
  ros__parameters:
    surface:
      name: linoleum
      mu_t: 0.39            # [-] toe-ground Coulomb friction (Fig. 8 best fit)
      mu_b: 0.4             # [-] body-ground Coulomb friction (Sec. VI-A)
      k_r: 0.67             # [-] front-leg impact restitution, eq. (16)
      torque_scale: [1.0, 1.0, 1.0] # [-] per pair (rear, middle, front) factor on the limits (14)
