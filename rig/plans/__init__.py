"""What a run measures and how it is decided, as data: sequence files (sequences/*.toml), procedure files
(procedures/*.toml), and the making of new sequences (an I- or D-optimal design and its travel order)."""
