# Ideal condition: no current, no disturbance, exact model, no noise, no friction, no actuator lag.
extends: auvms.yaml
model:
  environment:
    current: [0.0, 0.0]
    disturbance: [0.0, 0.0, 0.0, 0.0, 0.0]
    friction: false
thrusters:
  time_constant: 0.0
motors:
  time_constant: 0.0
sensors:
  pose_noise: [0.0, 0.0, 0.0]
  velocity_noise: [0.0, 0.0, 0.0]
  joint_position_noise: 0.0
  joint_velocity_noise: 0.0
  time_constant: 0.0
controller:
  model_scale: 1.0              # the controller's model is exact
