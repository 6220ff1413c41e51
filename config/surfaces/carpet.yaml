# Carpet (paper Table IV: mu_t 0.7, flips in 1 thrust, 100 %).
# Per-surface values only; robot constants live in config/robot.yaml.
/**:
  ros__parameters:
    surface:
      name: carpet
      mu_t: 0.7            # [-] toe-ground Coulomb friction
      mu_b: 0.5             # [-] body-ground Coulomb friction
      k_r: 0.67             # [-] front-leg impact restitution, eq. (16) (measured on linoleum)
      torque_scale: [1.0, 1.0, 1.0] # [-] per pair (rear, middle, front) factor on the limits (14)
