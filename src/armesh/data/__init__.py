"""Layer 3, data: shape sources (`sources`; `procedural` furniture is the embedded
default), preprocessing into token caches (`preprocess`) and the packed-batch
datamodule (`datamodule`).

Imports the geometry and tokens layers (preprocessing workers need nothing more), and
torch / lightning in the datamodule; never model, eval or above.
"""
