"""Offline evaluation: the paper's results tables and figures from bags."""
