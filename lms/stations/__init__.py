"""Stations: the registered simulator machines, their keys and their presence."""
