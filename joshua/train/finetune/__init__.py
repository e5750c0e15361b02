"""Pieces of the `lerobot` training backend (joshua/train/lerobot_finetune.py runs them in order):
`dataset` opens and checks a LeRobot v3 dataset and splits its episodes, `policy` builds the LeRobot
policy config and checks it against the dataset, `validation` scores held-out episodes."""
