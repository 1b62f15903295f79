"""Inference engines beside eager PyTorch: a diffusion policy's whole chunk computation
exported as one graph (:mod:`dpkit.engines.onnx`), run by another runtime behind the same
policy interface."""
