"""Physics verification of solved trajectories in MuJoCo (C MuJoCo on the CPU, MJX under jit + vmap)."""
