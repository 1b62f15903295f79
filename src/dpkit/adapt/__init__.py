"""Adaptive inference: criticality-driven denoising steps and robot speed."""
