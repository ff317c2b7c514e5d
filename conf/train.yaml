# python -m armesh.train [+experiment=NAME] [key=value ...]
defaults:
  - data: procedural
  - tokenizer: psc       # psc, face_order or bpt (sets data.tokenizer)
  - model: small
  - trainer: cpu
  - logger: wandb        # offline by default: no network needed
  - callbacks: default
  - _self_

task_name: train
seed: 0
ckpt_path: null          # a checkpoint to resume from ("last" resumes this run's last.ckpt)
compile: false

sampling:                # armesh generate / refine's defaults for this model (kept in its checkpoints)
  temperature: 1.0
  geometry_temperature: null  # PSC models: the coordinate bytes' temperature (null: temperature)
  label_temperature: null     # PSC models: the topology labels' and midpoint flags' (null: temperature)
  coarse_temperature: null    # PSC models: every id's temperature while the shape has
  coarse_vertices: 0          # fewer than coarse_vertices vertices (null: the above)
  top_k: null
  top_p: null
  keep_eos: false        # true: EOS is never cut by top_k / top_p (the model's stop probability decides)
  rerank: 1              # candidates drawn per shape; the model's likeliest is kept (1: plain sampling)
  rerank_branch: 0       # PSC models: the candidates share one draw up to this many vertices (0: whole draws)
  rerank_spread: 0.0     # pick from the whole pool, refusing shapes nearer than this quantile of its distances (0: per shape)

module:
  _target_: armesh.model.module.ARMeshLM
  _convert_: all         # plain lists among the checkpoint's hyperparameters
  lr: 1.0e-4
  weight_decay: 0.1
  betas: [0.9, 0.95]
  warmup_steps: 200
  total_steps: ${trainer.max_steps}
  min_lr_ratio: 0.1
  grad_clip: 1.0
  pretrained: null       # a checkpoint whose weights start fine-tuning

paths:
  root: ${hydra:runtime.cwd}
  cache: ${paths.root}/data/cache
  output: ${hydra:runtime.output_dir}

hydra:
  run:
    dir: outputs/${task_name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${task_name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
