"""Bench hardware behind one interface: the DBC, its codec, and the backends."""
