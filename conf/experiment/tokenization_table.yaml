# @package _global_
# The paper's tokenization table at small scale: one job per tokenizer (PSC on its BPE
# ids, face_order and bpt on their own ids), with the same model, shapes, optimizer,
# token budget per step and number of steps, unconditional, on procedural benches.
#   python -m armesh.train +experiment=tokenization_table
# then: python experiments/tokenization_table.py multirun/tokenization_table/<date> [...]
# A cut-off sweep resumes job by job (ckpt_path: last finds multirun/<task>/*/<tokenizer>/).
# The paper's setting: trainer=gpu model=paper data=shapenet_meshgpt data.categories=[bench]
defaults:
  - /callbacks@callbacks.sample_at_end: sample_at_end
  - override /data: procedural
  - override /model: small
  - override /trainer: cpu
  - override /logger: csv

task_name: tokenization_table
ckpt_path: last
data:
  categories: [bench]
  conditional: false
  source:
    n_per_category: 600        # seeds 0-599; held-out references use seeds from 100000
    seed: 0
  n_augment: 1
  vocab_size: 2048             # PSC's BPE; the face tokenizers have their own ids
  context: 2560                # covers the longest face_order bench (2,270 ids): none dropped
  max_tokens: 2560
  rows_per_batch: 1            # 2,560 tokens per step for every tokenizer
trainer:
  max_steps: 3600
  val_check_interval: 600
  limit_val_batches: 8
  precision: bf16-mixed
module:
  lr: 1.0e-3
  warmup_steps: 200
callbacks:
  sample_at_end:
    n_samples: 64
sampling:
  top_p: 0.9                   # fixed before the first run, the same for all three
hydra:
  mode: MULTIRUN
  sweep:
    dir: multirun/${task_name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${data.tokenizer}
  sweeper:
    params:
      tokenizer: psc,face_order,bpt
