# settings shared by every data source; the group is the datamodule's arguments
_target_: armesh.data.datamodule.ARMeshDataModule
_recursive_: false           # data.source is instantiated only when its shapes are needed
_convert_: all               # plain lists and dicts: the source config is part of the cache key
categories: [chair, table, bench, lamp]
filter_categories: null      # train on these categories only (fine-tuning)
penalties: [0.0, 1.0, 1.0]   # GSlim VEF penalties
n_augment: 4
augment_scale: [0.75, 1.25]  # per-axis scale range of an augmented copy (MeshGPT's)
quantize: null               # snap every copy to a grid of this many cells per axis before GSlim
val_fraction: 0.05
vocab_size: 16384
max_tokens: 8192             # longer sequences are dropped and counted
conditional: true            # a category token after BOS
context: 8192                # tokens per packed row; must cover the longest sequence
rows_per_batch: 1
num_workers: 0
preprocess_workers: 2
