# ablation=block ablation.joints=[foot] ablation.mode=lock|zero_torque
kind: block
joints: []     # required: the joints to block
mode: lock
