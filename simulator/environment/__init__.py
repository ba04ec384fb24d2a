"""Tunnel surfaces: the segmented Environment mesh, its builders, regions and file format."""
