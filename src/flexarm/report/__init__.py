"""Figures and the HTML report; they only read results."""
