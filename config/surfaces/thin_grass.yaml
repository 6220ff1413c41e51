# Thin grass (paper Table IV: friction not characterised, 90 % success in 1 thrust). mu_t 0.5 is an estimate between linoleum and packed dirt; the sim models no grass compliance or leg entanglement.
# Per-surface values only; robot constants live in config/robot.yaml.
/**:
  ros__parameters:
    surface:
      name: thin_grass
      mu_t: 0.5            # [-] toe-ground Coulomb friction  (estimate: not measured in the paper)
      mu_b: 0.45             # [-] body-ground Coulomb friction
      k_r: 0.67             # [-] front-leg impact restitution, eq. (16) (measured on linoleum)
      torque_scale: [1.0, 1.0, 1.0] # [-] per pair (rear, middle, front) factor on the limits (14)
