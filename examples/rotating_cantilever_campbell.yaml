# A uniform cantilever on a hub at constant speed Omega, hub radius 0,
# bending out of the plane of rotation (flapwise). Unit properties
# (rho A = EI = L = 1), so that lambda = Omega sqrt(rho A L^4 / EI) = Omega
# and omega_bar = omega sqrt(rho A L^4 / EI) = omega.
# `symflex modes` sweeps lambda = 0 .. 12: campbell.csv, campbell.png.
name: rotating_cantilever_campbell
parameters: {lambda: 6.0}
bodies:
  - name: blade
    beam:
      length: 1.0
      E: 1.0
      rho: 1.0
      A: 1.0
      I: 1.0
      ends: clamped-free
      planes: [z]            # flapwise
      modes: 10
      geometric_stiffening: true
    frame: attached
motion:
  type: prescribed
  axis: [0, 0, 1]
  angle: "lambda*t"
outputs:
  tip_flap: {kind: deflection, point: tip, component: z}
simulation: {t_end: 1.0}
analysis:
  time: 1.0
  frequencies: 3
  frequency_scale: 1.0       # report omega (rad/s) times sqrt(rho A L^4/EI) = 1
  sweep: {parameter: lambda, start: 0, stop: 12, num: 13}
