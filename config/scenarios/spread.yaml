# auvms benchmark: the paper scenario with every inertial and hydrodynamic parameter of the plant (hull mass,
# added mass, linear and quadratic damping, link masses, link drag coefficient, fluid density) drawn per seed
# within +-30 % of nominal; the controller keeps its model of the nominal plant (model_scale x nominal).
extends: ../auvms.yaml
benchmark:
  spread: 0.3
