# Kane, Ryan & Banerjee (1987): a cantilever on a hub spun up past its first
# bending frequency (2.91 rad/s) to 4 rad/s, in the plane of rotation.
# The same beam WITHOUT geometric stiffening: the linear floating-frame model
# softens and diverges once the hub speed passes the first bending frequency.
name: spin_up_beam_unstiffened
parameters: {Ts: 15.0, Os: 4.0}     # spin-up time (s), final hub speed (rad/s)
bodies:
  - name: beam
    beam:
      length: 8.0          # m
      E: 6.8952e+10        # Pa
      rho: 2766.67         # kg/m^3
      A: 7.2968e-5         # m^2
      I: 8.2189e-9         # m^4
      ends: clamped-free   # clamped to the hub at radius 0
      planes: [y]          # in-plane (chordwise) bending
      modes: 4
      geometric_stiffening: false
    frame: attached
planar: true
motion:
  type: prescribed
  axis: [0, 0, 1]
  # theta(t) with Omega(t) = Os/Ts (t - Ts/(2 pi) sin(2 pi t/Ts)) for t <= Ts, Os after
  angle: "piecewise(t <= Ts, Os/Ts*(t^2/2 + (Ts/(2*pi))^2*(cos(2*pi*t/Ts) - 1)), Os*(t - Ts/2))"
outputs:
  tip_deflection: {kind: deflection, point: tip, component: y}   # m, hub frame
  hub_torque: {kind: reaction_torque, component: z}             # N m
simulation:
  t_end: 20.0
  n_output: 401
  integrator: idas
  rtol: 1.0e-8
  atol: 1.0e-10
