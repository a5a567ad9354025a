"""Evaluation: pose error metrics, runners and result tables."""
