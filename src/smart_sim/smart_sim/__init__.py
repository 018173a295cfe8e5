"""Simulated arena: a hardware stand-in with an HTTP camera and Pololu serial endpoints."""
