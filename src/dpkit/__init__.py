"""dpkit: record, score, train, distill and evaluate visuomotor diffusion policies."""

__version__ = "0.1.0"
