"""Transports: the interface, an in-memory bus, the injected-impairment wrapper and Zenoh."""
