"""Layer 5, generation: constrained sampling over model and grammar (`sampler`) and the
writer of sample folders (`writer`, which uses eval's render and viewer).

Imports every layer below; never apps, callbacks, train or cli.
"""
