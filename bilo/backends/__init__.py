"""Backends that ship with bilo itself (no physics): `analytic`, and later `hardware`."""
