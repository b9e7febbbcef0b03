"""Figures of learned values and their histories, in the kinds drawn in the dissertation."""
