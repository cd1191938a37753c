"""Simulation: continuous runs on the generated C, sampled-data runs, MuJoCo, sweeps and worst case."""
