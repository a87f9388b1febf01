"""Liquid-filled cups: an equivalent mechanical sloshing model (``slosh_model``), a
slosh-aware optimal control problem (``slosh_ocp``) and a weakly-compressible SPH simulation
of the liquid in the conical cup (``sph`` with ``kernels``, ``neighbors``, ``geometry``,
``motion``) for a-posteriori verification (paper Section 6; docs/formulation.md, liquid-filled cups).

The SPH modules import only jax / numpy (no MuJoCo), so they run on a bare GPU machine.
"""
