"""Data files: the paper's numbers and published benchmark values, with their sources."""
