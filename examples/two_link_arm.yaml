# De Luca & Siciliano's planar two-link lightweight arm (IEEE T-SMC 21(4), 1991):
# links rho = 0.2 kg/m, l = 0.5 m, EI = 1 N m^2; hub inertias 0.1 kg m^2; a 1 kg
# hub at joint 2; a payload of 0.1 kg and 5e-4 kg m^2 at the tip. Two clamped
# modes per link, computed with the bodies beyond as tip mass and inertia (the
# exact modes of the link carrying them as a rigid tip body, tests/test_link_modes.py):
#   link 1 tip: hub 2 + link 2 + payload = 1.2 kg, inertia about joint 2
#     0.1 + 0.2*0.5^3/3 + 5e-4 + 0.1*0.5^2 = 0.133833 kg m^2;
#   link 2 tip: payload 0.1 kg, 5e-4 kg m^2.
# Section: A = 1e-4 m^2, rho = 2000 kg/m^3 (0.2 kg/m), I = 1e-9 m^4, E = 1e9 Pa
# (EI = 1); the section's own rotary inertia is negligible (1e-6 kg m^2).
# Horizontal plane (no gravity); a bang-bang torque on joint 1, joint 2 free. The torque is
# the input tau1: a controller can set it (symflex.simulate.integrate(..., u=...), the C
# loops <name>_rk4_integrate_u/_cb); left alone, it follows its default.
name: two_link_arm
planar: true
inputs:
  tau1: {unit: N m, default: "piecewise(t < 0.5, 0.2, t < 1.0, -0.2, 0)", min: -10, max: 10,
         description: motor torque on joint 1}
bodies:
  - name: hub1                      # motor hub of joint 1 (its mass sits on the axis)
    rigid: {mass: 1.0, inertia: [0, 0, 0.1]}
    joint: {type: revolute, parent: ground, axis: [0, 0, 1], drive: force, value: tau1}
  - name: link1
    beam: {length: 0.5, E: 1.0e+9, rho: 2000, A: 1.0e-4, I: 1.0e-9, ends: clamped-free, planes: [y],
           modes: 2, tip_mass: 1.2, tip_inertia: 0.133833}
    joint: {type: fixed, parent: hub1, at: origin}
  - name: hub2                      # hub of joint 2: 1 kg, 0.1 kg m^2, turns with link 2
    rigid: {mass: 1.0, inertia: [0, 0, 0.1]}
    joint: {type: revolute, parent: link1, at: tip, axis: [0, 0, 1]}
  - name: link2
    beam: {length: 0.5, E: 1.0e+9, rho: 2000, A: 1.0e-4, I: 1.0e-9, ends: clamped-free, planes: [y],
           modes: 2, tip_mass: 0.1, tip_inertia: 5.0e-4}
    joint: {type: fixed, parent: hub2, at: origin}
  - name: payload
    rigid: {mass: 0.1, inertia: [0, 0, 5.0e-4]}
    joint: {type: fixed, parent: link2, at: tip}
outputs:
  theta1: {kind: joint_coordinate, body: hub1}
  theta2: {kind: joint_coordinate, body: hub2}
  tip_x: {kind: position, body: payload, point: origin, component: x}
  tip_y: {kind: position, body: payload, point: origin, component: y}
  energy: {kind: energy}
simulation: {t_end: 3.0, n_output: 301, integrator: idas, rtol: 1.0e-8, atol: 1.0e-10}
