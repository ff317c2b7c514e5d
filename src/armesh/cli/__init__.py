"""The `armesh` command: one module per command group (geometry, tokens, model, apps),
shared options in `common`, the parser and error handling in `main`.

The CLI only parses arguments and calls the library; it may import every layer below it
(and `armesh.train` for the config composition of `armesh preprocess`).
"""
