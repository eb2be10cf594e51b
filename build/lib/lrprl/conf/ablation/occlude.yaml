# ablation=occlude ablation.entities=[torso]
kind: occlude
entities: []   # required: the entities to remove
