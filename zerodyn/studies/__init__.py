"""Batch drivers above the analysis: studies that run it over many configurations."""
