"""The Free-vs-Exo comparison of one trial (`pipeline`), the study's measure of a reduction
(`reduction`) and the reductions the study published (`study`)."""
