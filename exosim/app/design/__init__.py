"""The `exosim design` commands: device settings and support profiles judged by the
design objectives (`exosim.comparison.objectives`) of Free-vs-Exo comparisons.

`exosim design setting` (`setting_job`): the grid of device settings as a batch, each
setting's objectives over the trials (`setting_table`), an optional 1-D refinement of
B_c (`bracket_search`), and its files (`setting_files`).
"""
