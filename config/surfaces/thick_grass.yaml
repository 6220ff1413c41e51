# Thick grass (paper Table IV: friction not characterised, 0 % success: legs entangle and the ground gives). mu_t 0.35 is an estimate of the slippery, yielding contact; the sim models no entanglement.
# Per-surface values only; robot constants live in config/robot.yaml.
/**:
  ros__parameters:
    surface:
      name: thick_grass
      mu_t: 0.35            # [-] toe-ground Coulomb friction  (estimate: not measured in the paper)
      mu_b: 0.4             # [-] body-ground Coulomb friction
      k_r: 0.67             # [-] front-leg impact restitution, eq. (16) (measured on linoleum)
      torque_scale: [1.0, 1.0, 1.0] # [-] per pair (rear, middle, front) factor on the limits (14)
