# The paper's Example 1: two point masses joined by a spring, floating frame,
# spinning in the xy plane. Frame: Buckens (mean axes), as in the paper.
name: two_mass
bodies:
  - name: dumbbell
    lumped:
      masses: [1.0, 2.0]          # kg
      positions: [[0, 0], [1, 0]] # m
      names: [a, b]
      springs: [[a, b, 400.0]]    # N/m
    frame: buckens
planar: true
initial:
  angular_velocity: [0, 0, 6.0]   # rad/s, body components
  velocity: [0.1, 0.0, 0.0]       # m/s, inertial
  modes: [0.02]
outputs:
  stretch: {kind: elongation, points: [a, b]}
  omega_z: {kind: angular_velocity, component: z}
  energy: {kind: energy}
  angular_momentum_z: {kind: angular_momentum, component: z}
simulation:
  t_end: 10.0
  n_output: 1001
  integrator: idas
  rtol: 1.0e-10
  atol: 1.0e-12
