# Packed dirt (paper Table IV: mu_t 0.55, flips in 1 thrust, 100 %).
# Per-surface values only; robot constants live in config/robot.yaml.
/**:
  ros__parameters:
    surface:
      name: packed_dirt
      mu_t: 0.55            # [-] toe-ground Coulomb friction
      mu_b: 0.45             # [-] body-ground Coulomb friction
      k_r: 0.67             # [-] front-leg impact restitution, eq. (16) (measured on linoleum)
      torque_scale: [1.0, 1.0, 1.0] # [-] per pair (rear, middle, front) factor on the limits (14)
