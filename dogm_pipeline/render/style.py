"""Type sizes of every figure, in points: one place to make all pictures larger or smaller."""

#: Figure titles (``suptitle``).
FIGURE_TITLE_PT = 9
#: Panel titles.
TITLE_PT = 8
#: Axis labels and legends of plots.
LABEL_PT = 7
#: Tick labels, legend texts, notes.
SMALL_PT = 6
#: Instance ids written on the grid.
TINY_PT = 5
