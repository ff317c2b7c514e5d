# @package data
# BPT's blocked and patchified tokenization at its released defaults (no BPE)
tokenizer: bpt
