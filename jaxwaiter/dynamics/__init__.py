"""Rigid-body kinematics and dynamics of the arm and its objects, in JAX.

Notation (fixed for every module in this package):
  n          number of joints; k number of objects (cups)
  q, qd, qdd [n]  joint positions (rad or m), speeds, accelerations
  R, p       rotation [3, 3] and position [3] of a frame in the world frame
  spatial motion vector  (omega, v_O) [6]: angular velocity and the velocity of the body point
             that is momentarily at the world origin; spatial acceleration its time derivative
  spatial force vector   (n_O, f) [6]: moment about the world origin, force
  All spatial vectors are in world coordinates (Featherstone's convention, world frame).
  r_E        a point given in the tray frame E
  f_tray, M_P  force / moment the tray exerts on an object, at its footprint centre P
"""
