kind: mlp
mlp_hidden: [256, 256]
