kind: gn
gn_hidden: [256, 128]   # GN layer 1 and 2 widths (paper §3)
