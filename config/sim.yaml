# Simulated RHex 1.5 on MuJoCo: sim-only settings (rhex_flip.sim).
#
# Standard ROS 2 parameter file, like config/robot.yaml; the pure simulator
# loads it with rhex_flip.sim.load_sim_params(). The robot's physical
# constants are NOT repeated here: they come from config/robot.yaml and the
# surface file. Everything below is either a setting of the simulation itself
# or a number the paper is silent on, chosen once from physical reasoning that
# is written next to it. Nothing here is tuned to make a controller succeed.
# The optional `override:` section at the end replaces any physical constant
# for model-mismatch studies (the controller keeps reading robot.yaml).
# SI units; signs and frames: docs/CONVENTIONS.md.
/**:
  ros__parameters:
    sim:
      # --- Model -----------------------------------------------------------
      # planar: root slide x, slide z and pitch hinge (the paper's sagittal
      # model, 3 DOF + 12 leg DOF); 3d: a free root joint (6 DOF + 12).
      dimension: planar
      # --- Integration -----------------------------------------------------
      # Physics step [s]. The fastest mode that matters is a toe (m/3 = 27 g)
      # on its leg's radial spring and damper: sqrt(k/m_toe) = 267 rad/s, so
      # omega*dt = 0.13 at 0.5 ms, and the damper (m_toe/c = 1.8 ms) is
      # integrated implicitly. The contact itself must keep MuJoCo's
      # timeconst >= 2 timestep; at 1 ms it is nearly rigid next to the leg
      # (measured: 10 um of penetration under a 14 N toe load that compresses
      # the leg 7.3 mm), so the leg spring, not the contact, sets an impact.
      timestep: 0.0005
      # Physics steps per step() call: 4 x 0.5 ms = 2 ms, the 500 Hz rate of
      # the paper's maximal-thrust controller; the sensors are sampled once
      # per step() call.
      substeps: 4
      # implicitfast: joint damping and the motors' back-EMF term are
      # integrated implicitly (both are stiff at the toe and hip).
      integrator: implicitfast
      # Constraint solver (Newton) iterations and tolerance.
      solver_iterations: 50
      solver_tolerance: 1.0e-10
      # --- Contact ---------------------------------------------------------
      # Contacts exist only between the floor and the body box or a toe
      # sphere, as explicit MuJoCo pairs carrying the surface's mu_b / mu_t
      # (no geom-value mixing), condim 3 (sliding friction only).
      #
      # Stiction. MuJoCo's friction is regularized: a contact loaded below its
      # friction limit still creeps, at a speed proportional to the friction
      # reference time constant over impratio (measured). The paper's rear toes
      # *stick* (Sec. V-C), so: an elliptic cone, impratio 1000 and a short toe
      # friction time constant. Measured on the robot's own toe (a 1.4 kg sled
      # on one leg, test/test_sim_contact.py) at 90 % of its friction limit:
      # ~0.003 mm/s (impratio 100: ~0.03 mm/s, impratio 1: ~3 mm/s); creep grows
      # about linearly with the toe's load, hence the margin. noslip_iterations
      # (a hard-friction post-pass) had no measurable effect with the Newton
      # solver and elliptic cones here; it stays available, off.
      cone: elliptic
      impratio: 1000.0
      noslip_iterations: 0
      # Contact softness. The floor and the plastic shell/fibreglass toe are
      # far stiffer than the 1900 N/m leg, so the contact is made as stiff as
      # the step allows (timeconst = 2 timestep) and critically damped
      # (dampratio 1): it adds no bounce of its own, the leg spring and its
      # damper alone set the restitution of a leg impact.
      contact_timeconst: 0.001
      contact_dampratio: 1.0
      # solimp (dmin, dmax, width [m]): impedance 0.95 at first touch rising
      # to 0.99 within 1 mm of penetration (MuJoCo's default 0.9/0.95 lets
      # 5-10 % of the load through as penetration).
      contact_solimp: [0.95, 0.99, 0.001]
      # Friction reference time constants [s] (MuJoCo pair solreffriction):
      # how fast a sticking contact's slip is driven to zero. Short is crisp
      # stick onset and low creep; but MuJoCo's convex friction model lifts a
      # *sliding* contact by ~ mu * slip * timestep / timeconst per step (the
      # contact then chatters at the physics-step scale; the impulse per
      # period stays right, so the ground truth reports period averages).
      # Toe: 2 ms, the stick onset the paper's stiction detector looks for
      # must be sharp; a block decelerated by friction stops within 5 % of
      # the Coulomb time. Body: 20 ms, the body slides through the flip
      # (Sec. VI-D), so fewer tail lift-offs matter more than a crisp stop
      # (a sliding box stops ~2x later than Coulomb, within 4 % of its
      # Coulomb stopping distance).
      toe_friction_timeconst: 0.002
      body_friction_timeconst: 0.02
      # --- Motors and amplifier (Fig. 6, eq. 14/17) --------------------------
      # Battery EMF [V]: the paper's own simulation fixes v_s at 23.5 V,
      # "roughly modeling the average battery voltage drop" (Sec. VI-D).
      battery_voltage: 23.5
      # Battery internal resistance [ohm]; 0 = stiff source as in the paper's
      # simulation. With r > 0 the amplifiers' supply sags with the drawn
      # current, v_s = (E + r sum d_k e_k / R) / (1 + r sum d_k^2 / R)
      # (ideal-transformer amplifier, R = r_a + r_d), held over each step()
      # call. A 20-cell NiMH pack of that era is ~0.1-0.2 ohm.
      battery_resistance: 0.0
      # Armature inductance [H]; 0 = off (the paper's resistive model). The
      # Maxon RE25's terminal inductance is ~0.24 mH (issue 4), so the
      # electrical time constant L / (r_a + r_d) = 0.11 ms is 20x shorter
      # than the 2 ms control period: off by default, available to check that
      # it does not matter. When on, the drive voltage is filtered with that
      # time constant (exactly, per physics step); the back-EMF term is not
      # lagged (it changes on the mechanical time scale).
      motor_inductance: 0.0
      # RMS of a per-motor multiplicative torque error drawn once per reset
      # (gain mismatch of the resistive model). The paper reports ~6 % RMS
      # between desired and delivered torque (Sec. V-B); 0 = off, so that by
      # default the plant is the paper's motor model exactly, as in its own
      # simulation. Set 0.06 to study it.
      torque_error_rms: 0.0
      # --- Sensors ---------------------------------------------------------------
      # Sampled once per step() call (500 Hz). Their data-sheet figures (noise,
      # bias, range, encoder resolution) are the robot's own, in config/robot.yaml,
      # shared with the controller's uncertainty estimates.
      # --- Ground truth ------------------------------------------------------
      # A touching toe is "stuck" when the tangential speed of its contact
      # point is below this [m/s]: above the contact's static creep (< 0.1
      # mm/s) and far below the cm/s of a sliding toe.
      stuck_speed: 0.005
      # --- reset() ------------------------------------------------------------
      # After placing the robot, it is settled passively (zero duty: motors
      # short-circuited through the amplifier) until every joint speed is
      # below settle_speed [rad/s or m/s], at most settle_time [s].
      settle_time: 3.0
      settle_speed: 1.0e-3
      # --- Physical overrides (model mismatch) ---------------------------------
      # Any robot (config/robot.yaml `robot:`) or surface (config/surfaces/*
      # `surface:`) constant may be replaced for the simulated plant only, e.g.
      #   override:
      #     robot: {m: 9.0, I: 0.16, leg_stiffness: 1700.0}
      #     surface: {mu_t: 0.35}
      # Each value is validated with the robot's/surface's own ranges.
