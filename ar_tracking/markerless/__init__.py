"""Markerless tracking of CAD models and planar templates: training, detection, 6-DoF refinement, tracking."""
