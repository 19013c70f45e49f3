# A four-bar linkage with a flexible coupler in the horizontal plane: ground pivots 0.5 m apart,
# a rigid crank (0.15 m) driven at a constant 20 rad/s, an aluminium coupler (0.45 m, 8 x 8 mm:
# A = 6.4e-5 m^2, I = 3.4133e-10 m^4, E = 7e10 Pa, rho = 2700 kg/m^3) with three pinned-free bending
# modes, and a rigid rocker (0.35 m). The coupler's tip is pinned to the rocker's tip by a
# loop-closure joint; the initial joint angles are a guess that the loop fit corrects.
name: flexible_four_bar
planar: true
parameters: {omega: 20.0}
bodies:
  - name: crank
    rigid: {mass: 0.05, com: [0.075, 0, 0], inertia: [0, 0, 9.4e-5], points: {tip: [0.15, 0, 0]}}
    joint: {type: revolute, parent: ground, axis: [0, 0, 1], drive: prescribed, value: "1.0 + omega*t"}
  - name: coupler
    beam: {length: 0.45, E: 7.0e+10, rho: 2700, A: 6.4e-5, I: 3.4133e-10, ends: pinned-free,
           planes: [y], modes: 3}
    joint: {type: revolute, parent: crank, at: tip, axis: [0, 0, 1], q0: -0.9}
  - name: rocker
    rigid: {mass: 0.1, com: [0.175, 0, 0], inertia: [0, 0, 1.02e-3], points: {tip: [0.35, 0, 0]}}
    joint: {type: revolute, parent: ground, at: [0.5, 0, 0], axis: [0, 0, 1], q0: 1.9}
loops:
  - {name: pin, type: revolute, a: {body: coupler, point: tip}, b: {body: rocker, point: tip}}
outputs:
  rocker_angle: {kind: joint_coordinate, body: rocker}
  coupler_midspan_deflection: {kind: chord_deflection, body: coupler, point: mid, points: [root, tip],
                               component: y}
  constraint_drift: {kind: constraint_drift}
  crank_torque: {kind: joint_reaction, body: crank}
  energy: {kind: energy}
simulation: {t_end: 1.0, n_output: 1001, integrator: idas, rtol: 1.0e-8, atol: 1.0e-10}
