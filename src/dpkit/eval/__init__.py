"""Closed-loop evaluation: rollouts, statistics, figures."""
