# A spacecraft with two flexible solar-array booms: a free-floating rigid bus (500 kg,
# inertia diag(400, 300, 350) kg m^2) carrying two aluminium booms of 6 m on fixed joints at
# +-1 m along y, each with 2 clamped bending modes in both planes. A slew: a torque pulse of
# 20 N m about z for 10 s (smoothed on and off), then free coast. The booms lag and ring;
# linear and angular momentum stay those the torque gave; energy is the work of the torque.
name: spacecraft_appendages
bodies:
  - name: bus
    rigid: {mass: 500.0, inertia: [400.0, 300.0, 350.0], points: {left: [0, 1.0, 0], right: [0, -1.0, 0]}}
    joint: {type: free}
  - name: boom_left
    beam: {length: 6.0, E: 7.0e+10, rho: 2700, A: 4.0e-4, Iy: 2.0e-7, Iz: 2.0e-7, ends: clamped-free,
           planes: [y, z], modes: 2}
    joint: {type: fixed, parent: bus, at: left, quaternion: [0.7071067811865476, 0, 0, 0.7071067811865476]}
  - name: boom_right
    beam: {length: 6.0, E: 7.0e+10, rho: 2700, A: 4.0e-4, Iy: 2.0e-7, Iz: 2.0e-7, ends: clamped-free,
           planes: [y, z], modes: 2}
    joint: {type: fixed, parent: bus, at: right, quaternion: [0.7071067811865476, 0, 0, -0.7071067811865476]}
loads:
  - {type: torque, body: bus, frame: inertial,
     value: [0, 0, "piecewise(t < 10, 20*sin(pi*t/10)^2, 0)"]}
outputs:
  bus_rate_z: {kind: angular_velocity, body: bus, component: z}
  left_tip_lag: {kind: deflection, body: boom_left, point: tip, component: y}
  right_tip_lag: {kind: deflection, body: boom_right, point: tip, component: y}
  angular_momentum_z: {kind: angular_momentum, component: z}
  energy: {kind: energy}
simulation: {t_end: 30.0, n_output: 601, integrator: idas, rtol: 1.0e-8, atol: 1.0e-10}
