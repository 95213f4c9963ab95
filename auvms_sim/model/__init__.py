"""The robot models.

The planar robot of the paper: ``planar`` (``AUVMSModel``: Pinocchio + Fossen's hydrodynamics, the reference
and the test oracle; at run time the planar robot is a description like any other, on the compiled kernel) and
``actuators`` (thruster matrix B, lags, saturation).

Any vehicle-manipulator from a URDF (docs/robot_model.md): description, general dynamics, compiled kernel.

* ``description``: URDF (links, joints, inertias, visuals) + one YAML section (hydrodynamics, thrusters, joint
  motors and friction, sensors, environment) -> a typed, validated ``RobotDescription``.
* ``dynamics``: the reference model (Pinocchio + NumPy, free functions over (model, data) in Pinocchio's style,
  Fossen's names): M(q), C(q, nu) nu, D(nu_r) nu_r, g(eta), friction, B, forward dynamics, RK4 on the tangent
  space, energies.
* ``kernel``: the same equations compiled (numba): Featherstone RNEA + CRBA over the joint-tree arrays of the
  Pinocchio model, hydrodynamics in the same loop.

No rclpy, no auvms_control.
"""
