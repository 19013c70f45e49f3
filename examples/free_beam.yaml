# A free-free Euler-Bernoulli beam (aluminium, 2 m) with 4 bending modes,
# tumbling in 3-D: spin about an axis off the principal axes excites the
# modes through the centrifugal loads. Mean-axis (Buckens) frame.
name: free_beam
bodies:
  - name: beam
    beam:
      length: 2.0        # m
      E: 7.0e10          # Pa
      rho: 2700.0        # kg/m^3
      A: 1.0e-4          # m^2
      Iy: 8.0e-10        # m^4 (bending in z)
      Iz: 8.0e-10        # m^4 (bending in y)
      ends: free-free
      planes: [y, z]
      modes: 2           # per plane: 4 modes in all
    frame: buckens
initial:
  angular_velocity: [0.5, 2.0, 3.0]   # rad/s, body components
  modes: [0.002, 0.0, -0.001, 0.0]
outputs:
  energy: {kind: energy}
  angular_momentum_x: {kind: angular_momentum, component: x}
  angular_momentum_y: {kind: angular_momentum, component: y}
  angular_momentum_z: {kind: angular_momentum, component: z}
  tip_deflection_y: {kind: deflection, point: tip, component: y}
simulation:
  t_end: 10.0
  n_output: 1001
  integrator: idas
  rtol: 1.0e-8
  atol: 1.0e-10
