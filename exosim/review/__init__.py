"""Review output: figures, rerun recordings, Foxglove MCAP scenes, OpenSim's result files
and the HTML reports.

The package imports none of its modules: import them by name, so that a trial's report
(`report_html`) does not load rerun, Foxglove's schemas and matplotlib with the others.
"""
