"""Outputs of a processing run in input coordinates (summary.json; labelled.laz is written by app.io)."""
