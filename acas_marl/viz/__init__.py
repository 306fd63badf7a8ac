"""Figures (the paper's Figs. 2, 4-10 from result files) and GIFs of single encounters."""
