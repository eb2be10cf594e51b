# ablation=block ablation.joints=[foot] ablation.mode=lock|lock_at_zero|zero_torque
kind: block
joints: []     # required: the joints to block
mode: lock
