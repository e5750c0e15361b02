# LeRobot SmolVLA for backend=lerobot: fine-tunes the released base by default (it must already be in
# the local HF cache: `hf download lerobot/smolvla_base` on a machine with network; nothing
# downloads at run time). policy.path='' trains from scratch on the SmolVLM backbone named by
# overrides.vlm_model_name. The output loads in infer.py as model=smolvla (ai.model.checkpoint=<run dir>).
type: smolvla
path: lerobot/smolvla_base
overrides: {}     # SmolVLAConfig fields, e.g. +policy.overrides.chunk_size=50 +policy.overrides.freeze_vision_encoder=false
