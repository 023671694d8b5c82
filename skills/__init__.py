"""Pure algorithms of the Xperience robot: motion, control, vision, learning.

Nothing in this package imports pybullet, py_trees or rerun; every function is testable on
synthetic data alone.

Notation (used throughout, after pytransform3d)
-----------------------------------------------
* Frames: ``base`` (robot base, x forward, y left, z up, metres), ``cam`` (an OpenCV camera: x right,
  y down, z along the optical axis), ``head``, ``hand``, ``obj``.
* ``a2b`` is the homogeneous transform (4, 4) taking coordinates in frame ``a`` to frame ``b``:
  ``p_b = a2b @ p_a``. ``cam2base`` is the camera's pose in the base frame.
* Points are arrays of shape (n, 3); image points (n, 2) as ``(u, v)`` in pixels, u to the right,
  v downwards, with the centre of the top-left pixel at (0, 0).
* Joint vectors are (n_joints,) in rad, rad/s, rad/s^2; torques in N m; forces in N.
"""
