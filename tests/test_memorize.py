"""The paper's collection-fitting claim at small scale: a tiny model memorizes 4 shapes."""

import torch
import torch.nn.functional as F

from armesh.tokens.bpe import BPETokenizer
from armesh.data.datamodule import pack_rows
from armesh.data.procedural import generate
from armesh.geometry.gslim import encode
from armesh.model.network import GPT, GPTConfig
from armesh.tokens.layout import encode_psc, split_segments
from armesh.tokens.decode import decode_tokens


def test_tiny_model_memorizes_four_procedural_shapes():
    torch.manual_seed(0)
    shapes = [generate(c, 1) for c in ("chair", "table", "bench", "lamp")]
    encoded = [encode_psc(encode(s)) for s in shapes]
    bpe = BPETokenizer.train([split_segments(t, s) for t, s in encoded], vocab_size=1024)
    sequences = [bpe.encode(t, s) for t, s in encoded]
    batch = next(pack_rows(sequences, context=sum(map(len, sequences)), rows=1))
    model = GPT(GPTConfig(vocab_size=bpe.vocab_size, n_layer=2, n_head=4, n_embd=128,
                          max_seq_len=4096))
    optimizer = torch.optim.AdamW(model.parameters(), lr=3e-3, weight_decay=0.0)
    mask = batch["targets"] != -100
    accuracy = 0.0
    for step in range(200):
        logits = model(batch["idx"], doc_ids=batch["doc_ids"])
        loss = F.cross_entropy(logits.flatten(0, 1), batch["targets"].flatten(), ignore_index=-100)
        accuracy = (((logits.argmax(-1) == batch["targets"]) & mask).sum() / mask.sum()).item()
        if accuracy >= 0.95:
            break
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert accuracy >= 0.95, f"token accuracy {accuracy:.3f} after {step + 1} steps"
    # the memorized sequences are still real shapes: greedy teacher-forced targets decode
    for t, _ in encoded:
        decode_tokens(t)
