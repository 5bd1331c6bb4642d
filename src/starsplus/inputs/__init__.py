"""Inputs: read a street network and a demand into plain arrays.

Network formats (GraphML, DIMACS, Wallar, CSV, synthetic), clip polygons and taxi zones; demand formats
(TLC every schema, node tables, our table, synthetic), cleaning, snapping to nodes, time windows and
scaling. Everything here returns :class:`starsplus.types.Network` or :class:`starsplus.types.Requests`.
"""
