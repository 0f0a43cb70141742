"""Hyperelastic solid: materials, the mixed u-p solver, the soft-wing section and benchmarks."""
