"""The physics of the machine, independent of any simulator.

Chassis parameters (``machine``), chassis state and orientation (eq. 8), the analytic
wheel loads (``loads``, ``symbolic``), the σ cost, tip-over moments and the Force-Angle
measure, and the pinocchio arm model (the arm's wrench on the chassis).
"""
