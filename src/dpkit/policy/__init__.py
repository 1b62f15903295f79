"""Diffusion policy: encoder, conditional U-Net, training, checkpoints, policy interface."""
