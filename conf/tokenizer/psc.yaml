# @package data
# ARMesh's own: PSC base tokens (GSlim, vertex splits), then BPE to data.vocab_size
tokenizer: psc
