"""The ILP baseline (Alonso-Mora et al. 2017, with the paper's meeting points): RV and RTV graphs, travel(v, T), the HiGHS assignment."""
