# @package _global_
# The paper's experiment (Figs 4 and 5) at the default settings: the 13 holes,
# the default gains. Kept as an explicit experiment so sweeps can name it.
seed: 0
