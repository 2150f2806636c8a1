"""Analysis numerics."""
