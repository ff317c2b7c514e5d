"""Layer 2, tokens: the paper's token layout (`layout`), the grammar phi (`grammar`) and
its vectorized mask (`kindmask`), decoding through the grammar (`decode`) and BPE (`bpe`).

Imports the geometry layer, numpy and tokenizers; never torch, lightning or hydra, so
preprocessing workers stay light.
"""
