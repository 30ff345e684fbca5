"""Bring-up: the self-test of the motors and encoders (selftest) and its pure analysis."""
