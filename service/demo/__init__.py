"""The main job end to end on the shipped example cells (`cellseq demo`), and its demo data."""
