# add to a run with: +callbacks@callbacks.sample_metrics=sample_metrics
_target_: armesh.callbacks.SampleMetrics
every_n_validations: 1  # sample at every N-th validation run
n_samples: 16
n_reference: 64
ratios: [0.1, 0.2, 0.5, 1.0]
max_tokens: ${data.context}
output_dir: ${paths.output}
