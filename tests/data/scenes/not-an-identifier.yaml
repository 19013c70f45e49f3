# A valid scene whose file name is not an identifier: its name defaults to "scene".
bodies:
  - beam: {length: 1.0, E: 7.0e10, rho: 2700, A: 1.0e-4, I: 1.0e-9}
