"""Layer 1, geometry: simplicial complexes and mesh files (`complex`, `io`, `primitives`,
`examples`), GSlim simplification (`gslim`) and progressive simplicial complexes (`psc`).

Imports numpy, scipy and trimesh only: never torch, lightning, hydra or another layer.
"""
