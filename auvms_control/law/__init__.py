"""The paper's task-space law: ``controller`` (eq. 10, variants, null space), ``estimator`` (eq. 11, corrected),
``allocation`` (thrusters), ``task_model`` (M_mu, N_mu, J_bar, dM_mu/dt), ``fastlaw`` (compiled), and ``general``
(the law for any robot of ``auvms_sim.model``). No rclpy."""
