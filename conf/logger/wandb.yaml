_target_: lightning.pytorch.loggers.WandbLogger
project: armesh
name: ${task_name}
save_dir: ${paths.output}
offline: true      # no network needed; `wandb sync` uploads later
