"""Dynamics: inverse dynamics, static optimisation, the glenohumeral reaction."""
