"""Plots: prediction bands, results figures, skeleton strips and animations."""
