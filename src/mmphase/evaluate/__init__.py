"""Evaluation: estimates against truth, metrics, figures and reports."""
