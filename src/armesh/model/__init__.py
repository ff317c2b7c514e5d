"""Layer 3, model: the decoder (`network`, nanoGPT style), its LightningModule (`module`)
and the checkpoint contract (`checkpoint`).

Imports torch, lightning and the geometry and tokens layers; never data, eval or above.
"""
