"""Demonstrations: scripted experts, human teleoperation and the recorder."""
