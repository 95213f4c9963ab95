"""The paper's task-space law, once: ``general`` (the law for any robot of ``auvms_sim.model``: ``law`` the
variants and the NumPy reference, ``compiled`` the same update in one numba call, ``task`` M_mu, N_mu, J_bar,
dM_mu/dt, ``estimator``, ``allocation``); ``controller`` (its planar front end, ``TaskSpaceController``, and the
planar parameters), ``estimator`` (eq. 11, corrected: the formula), ``allocation`` (the planar 3-DOF allocation,
kept as the tests' planar oracle). No rclpy."""
