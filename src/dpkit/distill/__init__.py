"""Distillation of diffusion policies to few denoising steps."""
