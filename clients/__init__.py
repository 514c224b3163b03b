"""Example clients of the roughcharge service (Python, Yade, pure-numpy DEM, OpenFOAM)."""
