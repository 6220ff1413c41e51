# Linoleum with the paper's artificially cut torque limits (Sec. V-E): the limits (14) cut by 20 % rear, 20 % middle, 90 % front, so that one thrust cannot flip RHex and the energy pumping must (paper: 10 of 10 runs flip after exactly 3 thrusts).
# Per-surface values only; robot constants live in config/robot.yaml.
/**:
  ros__parameters:
    surface:
      name: linoleum_scaled
      mu_t: 0.39            # [-] toe-ground Coulomb friction
      mu_b: 0.4             # [-] body-ground Coulomb friction
      k_r: 0.67             # [-] front-leg impact restitution, eq. (16) (measured on linoleum)
      torque_scale: [0.8, 0.8, 0.1] # [-] per pair (rear, middle, front) factor on the limits (14)
