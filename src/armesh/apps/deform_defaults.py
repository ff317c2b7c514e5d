"""The deformation's default settings, apart from `deform` itself: the CLI's parser reads
them for every command, and importing `deform` (scipy.sparse, ARAP) cost each command
about half a second."""

SMOOTHING = 0.35  # blend length L in mean skeleton edge lengths
ITERATIONS = 4  # local/global ARAP rounds after the first solve
