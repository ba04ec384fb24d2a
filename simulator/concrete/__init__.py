"""The spray and the concrete: jet sampling, ray casting, adhesion, deposition, sag and fall-out."""
