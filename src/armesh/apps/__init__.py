"""Layer 6, applications: refinement of a coarse input (`refine`), PSC skeletons
(`skeleton`), skeleton-driven deformation (`deform`, `arap`) and OBJ editing (`edit`).

Imports every layer below; never callbacks, train or cli.
"""
