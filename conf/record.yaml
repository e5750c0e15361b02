# Entry config of record.py: record teleoperated episodes into a dataset (proto DataStoreConfig).
# Every key below `hydra` mirrors a SystemConfig field; see docs/data_collection.md.
#   python record.py                                   # sim arm + scripted teleop → LeRobot dataset
#   python record.py data_store=parquet ai.data_store.num_episodes=5
#   python record.py run.with_sim=false ai.data_store.teleop='' ai.data_store.auto_start=false   # real robot
defaults:
  - robot: sim_arm
  - data_store: lerobot   # each option is `# @package ai.data_store`, so `data_store=parquet` works
  - _self_
  - experiment: null      # conf/experiment/record_*.yaml: a whole recording setup (record_pick_place)

operation_mode: DATA_COLLECTION

ai:
  data_store:
    # the recording session (storage and format come from the data_store group)
    teleop: scripted        # scripted | keyboard | ee_keyboard | gamepad | expert | '' (an external teleoperator publishes)
    auto_start: true        # false: wait for "start" (topic, service or SPACE)
    episode_time_s: 10      # save each episode after this long; 0 = only on "save"
    reset_time_s: 1         # pause between automatic episodes
    num_episodes: 2         # stop after this many saved episodes; 0 = until "stop"
    control_topic: /recorder/control
    max_input_age_ms: 250   # an input older than this at a frame tick drops the frame
    max_frame_gap_s: 0.25   # an episode with two frames further apart than this (capture time) is ...
    frame_gap_policy: mark  # ... marked (joshua/frame_gap_exceeded) or, with discard, not saved
    on_interrupt: discard   # Ctrl-C / SIGTERM: discard | save the open episode, then exit
    episode_info_topic: ""  # std_msgs/String JSON from the robot/sim, stored per episode; "state": success|timeout|failure ends it
    discard_failed: false   # with episode_info_topic: discard episodes whose last info says "success": false
    reset_service: ""       # std_srvs/Trigger called before each episode (e.g. /sim/reset_episode)
    reset_timeout_s: 0      # how long the reset may take; 0 = the default (10 s)

run:
  name: record
  duration_s: 0      # 0 = until the session stops (num_episodes, "stop", Ctrl-C)
  with_sim: true     # start the simulated MuJoCo arm beside the recorder
  log_level: INFO

hydra:
  job:
    chdir: false
  run:
    dir: outputs/${run.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/${run.name}/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
