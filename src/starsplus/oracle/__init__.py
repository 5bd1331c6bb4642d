"""Oracle: travel-time and path queries on the driving network, and the walking sets.

Two oracles answer the same queries (:mod:`starsplus.oracle.query`) behind one protocol
(:class:`starsplus.oracle.protocol.Oracle`): the full matrix (:mod:`starsplus.oracle.matrix`) and
the paper's cover cache (:mod:`starsplus.oracle.cover`); :mod:`starsplus.oracle.select` picks one. :mod:`starsplus.oracle.walking` gives the meeting-point sets.
"""
