"""A tiny pure-numpy DEM shaker example using the roughcharge client (no Yade needed)."""
