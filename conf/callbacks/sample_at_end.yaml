# add to a run with: +callbacks@callbacks.sample_at_end=sample_at_end
_target_: armesh.callbacks.SampleAtEnd
output_dir: ${paths.output}/samples
n_samples: 32            # shared equally among the categories
seed: 0
ratios: [0.1, 0.2, 0.5, 1.0]
max_tokens: ${data.context}
pictures: true           # false: no PNGs (armesh.generate.writer.write_pictures draws them later)
