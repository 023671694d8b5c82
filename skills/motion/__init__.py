"""Motor knowledge: dynamic movement primitives, their generalisation, and the reaches they learn from.

Modules
-------
* :mod:`~skills.motion.minimum_jerk` — minimum-jerk point-to-point paths (Flash & Hogan), the
  coach's and the benchmark's ideal reaches.
* :mod:`~skills.motion.dmp` — the discrete DMP of Forte et al. Eqs. (1)-(4), fitted by Eqs. (7)-(9):
  :func:`~skills.motion.dmp.fit_dmp`, :meth:`~skills.motion.dmp.DMP.rollout` and the stateful
  :class:`~skills.motion.dmp.DMPRunner` for the control loop.
* :mod:`~skills.motion.generalize` — MPG: Gaussian process regression from task queries to DMP
  parameters (Eqs. 10-16), and leave-one-out cross-validation (L1OCV) over the kernel count.
* :mod:`~skills.motion.lwr` — RTG, the baseline of Ude et al. (2010): locally weighted regression
  over raw, time-normalised trajectories, then a DMP fit.
* :mod:`~skills.motion.kinematics`, :mod:`~skills.motion.ik` — double-precision URDF forward
  kinematics and a damped-least-squares inverse kinematics of one arm.

Notation (after the paper)
--------------------------
* ``dof`` — degrees of freedom encoded (joint angles in rad, or Cartesian coordinates in m).
* ``T`` — samples on one trajectory; ``t`` (T,) their times in s, ``t[0] = 0``.
* ``y`` (T, dof) positions, ``yd`` (T, dof) velocities, ``ydd`` (T, dof) accelerations.
* DMP, per degree of freedom with a common phase ``x``::

      tau z' = alpha_z (beta_z (g - y) - z) + f(x)        (1)
      tau y' = z                                          (2)
      tau x' = -alpha_x x,   x(0) = 1                     (3)
      f(x)   = sum_k w_k psi_k(x) / sum_k psi_k(x) * x,  psi_k(x) = exp(-h_k (x - c_k)^2)   (4)

  ``N`` kernels with centres ``c_k = exp(-alpha_x (k-1)/(N-1))``, ``k = 1..N`` and widths
  ``h_k = 1 / (c_{k+1} - c_k)^2`` (``h_N = h_{N-1}``); ``w`` (N, dof) weights; ``g`` (dof,) goal;
  ``y0`` (dof,) start; ``tau`` the duration in s (the phase at ``t = tau`` is ``exp(-alpha_x)``).
* A trajectory database holds ``M`` examples (the paper's NumEx): queries ``Q`` (M, m) — the task
  parameters, e.g. the reach target in m (m = 3) — and per example ``(w_i, g_i, tau_i)``.
* GPR: ARD squared-exponential kernel ``k(q, q') = sigma_f^2 exp(-1/2 sum_d (q_d - q'_d)^2 / l_d^2)``
  plus noise ``sigma_n^2`` on the diagonal; ``z = (K + sigma_n^2 I)^-1 y`` (Eq. 15) and the query
  ``y* = sum_i k(q*, q_i) z_i`` (Eq. 16).

Nothing here imports pybullet, py_trees or rerun.
"""
