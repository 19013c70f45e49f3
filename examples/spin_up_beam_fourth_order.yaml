# The spin-up beam of examples/spin_up_beam.yaml (Kane, Ryan & Banerjee 1987) with
# the next order of geometric nonlinearity and modes suited to the spin:
#  * stiffening_order: 4 keeps the inextensible beam's quartic foreshortening
#    (-1/8 int v'^4), the curvature's EI/2 int v''^2 v'^2 and the kinetic energy
#    through fourth degree: the second-order model's own error (7.9e-4 m at the
#    tip, a 0.53 m deflection) drops to 1.1e-4 m;
#  * spin: the 4 modes are those of the beam spinning at 3 rad/s (between the
#    first bending frequency, 2.91 rad/s, and the final 4 rad/s), which the
#    beam spends most of its time near: 2.5e-5 m (docs/stiffening.md).
name: spin_up_beam_fourth_order
parameters: {Ts: 15.0, Os: 4.0}     # spin-up time (s), final hub speed (rad/s)
bodies:
  - name: beam
    beam:
      length: 8.0          # m
      E: 6.8952e+10        # Pa
      rho: 2766.67         # kg/m^3
      A: 7.2968e-5         # m^2
      I: 8.2189e-9         # m^4
      ends: clamped-free
      planes: [y]
      modes: 4
      geometric_stiffening: true
      stiffening_order: 4
      spin: [0, 0, 3.0]    # rad/s, body frame: the modes of the beam spinning about z
    frame: attached
planar: true
motion:
  type: prescribed
  axis: [0, 0, 1]
  angle: "piecewise(t <= Ts, Os/Ts*(t^2/2 + (Ts/(2*pi))^2*(cos(2*pi*t/Ts) - 1)), Os*(t - Ts/2))"
outputs:
  tip_deflection: {kind: deflection, point: tip, component: y}   # m, hub frame
  hub_torque: {kind: reaction_torque, component: z}             # N m
simulation:
  t_end: 20.0
  n_output: 401
  integrator: rk
  rk_steps: 2              # 25 ms steps: inside RK4's stability limit for the 16 Hz fourth mode
