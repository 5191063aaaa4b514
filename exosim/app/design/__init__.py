"""`exosim design`: the device setting (`design setting`) judged by the design
objectives (`exosim.comparison.objectives`) of Free-vs-Exo comparisons, the device
that delivers a support profile (`design device`, `device_job`), and the support
profile that minimises an objective over trials (`design profile`, `profile_job`;
its starts on a Dask cluster, `profile_tasks`).

For `design setting`, the grid of device settings runs as a batch (`setting_job`);
each setting's objectives over the trials and the best (`setting_table`); an optional
1-D refinement of B_c (`bracket_search`); the files it writes (`setting_files`).
"""
