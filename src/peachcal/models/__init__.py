"""Constitutive laws as plain NumPy functions: creep compliances and friction."""
