# The 6-DOF platform of Jing & Li, IEEE Access 2022, Table 1 and appendix, in SI units (REP-103).
# Conversions: 1 mm = 1e-3 m, 1 kg*mm^2 = 1e-6 kg*m^2, g = 9806 mm/s^2 = 9.806 m/s^2.
#
# Frames: base frame {A} at the centre of the base hinge circle, z up.
# Platform frame {B}: origin at the platform's centre of mass, axes parallel to {A} at home.
# Home pose: origin at (0, 0, 0.3825) m, identity rotation (the paper's z0 = 382.5 mm).
platform:
  # A_i in the base frame, m (paper appendix, "static platform hinge point position").
  base_points:
    - [0.045, -0.16794228634, 0.03025]
    - [-0.045, -0.16794228634, 0.03025]
    - [-0.16794228634, 0.045, 0.03025]
    - [-0.12294228634, 0.12294228634, 0.03025]
    - [0.12294228634, 0.12294228634, 0.03025]
    - [0.16794228634, 0.045, 0.03025]
  # B_i in the platform frame, m. The paper prints B2 x = -73.0508076 mm; all six B_i lie on
  # one circle of radius 103.53 mm, so B2 x = -73.20508076 mm (a dropped digit).
  platform_points:
    - [0.07320508076, -0.07320508076, -0.0365]
    - [-0.07320508076, -0.07320508076, -0.0365]
    - [-0.100, -0.02679491924, -0.0365]
    - [-0.02679491924, 0.100, -0.0365]
    - [0.02679491924, 0.100, -0.0365]
    - [0.100, -0.02679491924, -0.0365]
  platform_mass: 0.815              # kg (m)
  # Platform inertia about its centre of mass, platform frame, kg*m^2 (paper: diag(4038, 4038, 8076) kg*mm^2).
  platform_inertia:
    - [4.038e-3, 0.0, 0.0]
    - [0.0, 4.038e-3, 0.0]
    - [0.0, 0.0, 8.076e-3]
  cylinder_mass: 0.88               # kg (m_i1), the lower body of a leg, turns about A_i
  piston_mass: 0.14                 # kg (m_i2), slides in the cylinder, same angular velocity
  cylinder_com_distance: 0.090      # m (c_i1), from A_i along the leg
  piston_com_distance: 0.111        # m (c_i2), from B_i back along the leg
  # kg*m^2 (I_xxi = 3786 kg*mm^2): sum of both bodies' transverse moments of inertia about
  # their own centres of mass; no inertia about the leg axis (legs do not spin).
  leg_transverse_inertia: 3.786e-3
  gravity: [0.0, 0.0, -9.806]       # m/s^2, base frame
  home_position: [0.0, 0.0, 0.3825] # m, platform origin at home, identity rotation
  # Stroke limits, m. At home every leg is 0.33086 m long; the paper's motions span 0.3261-0.3356 m
  # (Section III sinusoid) and 0.3309-0.3766 m (Section IV). The limits leave more than 40 mm of
  # margin beyond both, for feedback transients and quintic moves around home, and stay far longer
  # than c_i1 and c_i2 (a shorter leg would put a centre of mass past a hinge).
  min_leg_length: 0.270
  max_leg_length: 0.420
  # N, per actuator. The paper's motions need 2.3-3.9 N; 200 N leaves room for feedback and fast
  # moves while still catching a runaway controller.
  max_force: 200.0
  # Optional: a payload fixed to the platform (the paper has none; docs/payload.md).
  # payload:
  #   mass: 2.0                  # kg
  #   com: [0.0, 0.0, 0.05]      # m, its centre of mass in the platform frame
  #   inertia: [[2.0e-3, 0.0, 0.0], [0.0, 2.0e-3, 0.0], [0.0, 0.0, 3.0e-3]]  # kg*m^2, about its centre of mass
