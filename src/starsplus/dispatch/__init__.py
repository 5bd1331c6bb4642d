"""Dispatch: who serves each request, behind one interface (:mod:`starsplus.dispatch.protocol`; by name
in :mod:`starsplus.dispatch.registry`).

The greedy STaRS+ heuristic (:mod:`~starsplus.dispatch.greedy`), its batch variants USTaRS+ / WSTaRS+
(:mod:`~starsplus.dispatch.batch`) and the ILP baseline (:mod:`~starsplus.dispatch.ilp`) share the
candidate search (:mod:`~starsplus.dispatch.candidates`), the insertion kernels
(:mod:`~starsplus.dispatch.insertion`) and the meeting-point search (:mod:`~starsplus.dispatch.meeting`).
"""
