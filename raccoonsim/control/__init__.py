"""Policies: generators of Move / Wait / Measure that never touch SimPy (:mod:`.protocol`)."""
