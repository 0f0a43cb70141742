"""Incompressible flow: stabilised Navier-Stokes (ALE), k-omega SST, wall distance, forces."""
