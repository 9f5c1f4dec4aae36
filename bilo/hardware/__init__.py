"""The lab rig: the controller board's serial protocol, the metabolic cart's breath stream, the
`hardware` backend that drives them, and an emulator of both for tests (hardware-protocol.md)."""
