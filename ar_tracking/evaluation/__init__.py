"""Trajectory evaluation against truth: association, Umeyama alignment, ATE/RPE, timing offset."""
