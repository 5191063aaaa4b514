"""The application: the `exosim` command, its jobs (trial, ik, profile, device check,
demo, batch) and their output folders."""
