# One shared-control session: the parameters of every node (ROS 2 params-file format, one
# section per node name) and of the orchestrator. `tov_session --config FILE` reads it; each
# node section also works alone: `<exe> --ros-args --params-file config/session.yaml`.

path_provider:
  ros__parameters: {}

slave_arm:
  ros__parameters: {}

haptic_master:
  ros__parameters: {}

tov_cue:
  ros__parameters: {}
