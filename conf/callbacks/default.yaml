checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output}/checkpoints
  save_last: true
  every_n_train_steps: ${trainer.val_check_interval}
  save_top_k: 1
  monitor: val/loss
  mode: min
