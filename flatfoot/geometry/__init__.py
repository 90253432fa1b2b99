"""Geometry shared by the stages: distances between surfaces, level sets, lofts, exact intersection tests and
tetrahedra. Imports no stage."""
