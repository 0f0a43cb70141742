"""Partitioned fluid-structure coupling: data mapping, mesh motion, acceleration, driver."""
