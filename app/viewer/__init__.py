"""The browser viewer of a processed building: labelled leaves, storeys, the graph and routes.

Kept light: ``octonav`` imports this package at start-up for the ``view`` command's default.
"""

#: default largest number of cells drawn per class; WebGL markers stay interactive well beyond 4 x this
MAX_CELLS_PER_CLASS = 60_000
