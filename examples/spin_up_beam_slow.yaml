# The spin-up beam of examples/spin_up_beam.yaml, spun to a tenth of its first
# bending frequency (0.291 rad/s). With effects: auto, symflex estimates the
# centrifugal stiffening and softening at ~1 % of the elastic forces (below
# the default tolerance 0.02) and drops them; the tip deflection changes by
# 0.1 % of its peak (tests/test_effects.py, docs/effects.md).
name: spin_up_beam_slow
parameters: {Ts: 15.0, Os: 0.291}   # spin-up time (s), final hub speed: a tenth of omega_1 (rad/s)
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
      geometric_stiffening: true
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
effects: auto              # keeps what matters here; drops geometric stiffening and softening
simulation:
  t_end: 20.0
  n_output: 401
  integrator: idas
  rtol: 1.0e-8
  atol: 1.0e-10
