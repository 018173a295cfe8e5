"""Petri-net engine and task nets, the supervisor, the legacy TCP gateway, the operator dashboard and the smart CLI."""
