"""Seeing a run: the HTML report, the side-by-side comparison and the map animation (from run directories alone)."""
