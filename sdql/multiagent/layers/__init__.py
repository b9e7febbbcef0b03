"""Layers of supervisors over regions (the dissertation's Recommendation 6)."""
