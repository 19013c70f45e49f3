# A flexible slider-crank in the horizontal plane (after the benchmark of Song & Haug 1980 and
# Jonker 1990): a rigid crank of 0.15 m driven at a constant 150 rad/s, a steel connecting rod of
# 0.30 m and 6 mm diameter (E = 2e11 Pa, rho = 7870 kg/m^3; A = 2.8274e-5 m^2, I = 6.3617e-11 m^4)
# with three pinned-free bending modes, and a slider on the x axis. The rod hangs on the crank tip;
# its tip is pinned to the slider by a loop-closure joint (an index-1 DAE with Baumgarte
# stabilisation). Started from rest in shape with the crank already at full speed.
name: flexible_slider_crank
planar: true
parameters: {omega: 150.0}
bodies:
  - name: crank
    rigid: {mass: 0.038, com: [0.075, 0, 0], inertia: [0, 0, 7.4e-5], points: {tip: [0.15, 0, 0]}}
    joint: {type: revolute, parent: ground, axis: [0, 0, 1], drive: prescribed, value: "omega*t"}
  - name: rod
    beam: {length: 0.30, E: 2.0e+11, rho: 7870, A: 2.8274e-5, I: 6.3617e-11, ends: pinned-free,
           planes: [y], modes: 3}
    joint: {type: revolute, parent: crank, at: tip, axis: [0, 0, 1]}
  - name: slider
    rigid: {mass: 0.033, inertia: [0, 0, 1.0e-6]}
    joint: {type: prismatic, parent: ground, axis: [1, 0, 0], q0: 0.45}
loops:
  - {name: pin, type: revolute, a: {body: rod, point: tip}, b: {body: slider, point: origin}}
outputs:
  slider_x: {kind: joint_coordinate, body: slider}
  rod_midspan_deflection: {kind: chord_deflection, body: rod, point: mid, points: [root, tip], component: y}
  constraint_drift: {kind: constraint_drift}
  crank_torque: {kind: joint_reaction, body: crank}
  crank_angle: {kind: joint_coordinate, body: crank}
  energy: {kind: energy}
simulation: {t_end: 0.2, n_output: 401, integrator: idas, rtol: 1.0e-8, atol: 1.0e-10}
