"""Analyses read solutions and equilibria; they never re-implement physics."""
