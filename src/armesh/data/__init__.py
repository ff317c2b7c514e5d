"""Embedded default data: procedural furniture in the paper's four ShapeNet categories.

`armesh.data.procedural` makes chairs, tables, benches and lamps from low-poly parts, so
training, sampling and the experiments have a data set with no download at all.
"""
