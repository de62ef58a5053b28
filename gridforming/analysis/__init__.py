"""Energy-shaping analysis of one converter on its grid model (the paper, Section III)."""

from .census import StationaryPoint, far_field_radius, stationary_points, winding_check
from .critical import alpha_sweep, critical_alpha, origin_alpha, solve_bifurcation
from .design import CertifiedRegion, certified_region, decay_check, design_gains
from .energy import SMIBEnergy, high_voltage_solution

__all__ = [
    "SMIBEnergy", "high_voltage_solution", "StationaryPoint", "stationary_points", "winding_check",
    "far_field_radius", "alpha_sweep", "critical_alpha", "origin_alpha", "solve_bifurcation",
    "CertifiedRegion", "certified_region", "design_gains", "decay_check",
]
