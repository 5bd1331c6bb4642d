"""Analysis of run directories: experiments (grids of runs), figures, by-region metrics, and the HTML
report, comparison and animation. Everything here reads run directories only.
"""
