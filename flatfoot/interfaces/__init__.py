"""The external geometry tools, each wrapped in one module: :mod:`.tetgen`, :mod:`.pymeshlab` (VCG),
:mod:`.manifold` (manifold3d) and :mod:`.libigl`. Nothing else in the package imports those libraries."""
