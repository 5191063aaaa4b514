"""The Free-vs-Exo comparison of one trial (`pipeline`) and the study's reductions
(`reduction`)."""
