rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 1999000000
  starting_time:
    nanoseconds_since_epoch: 1000000
  message_count: 6742
  topics_with_message_count:
  - topic_metadata:
      name: /clock
      type: rosgraph_msgs/msg/Clock
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 1
        reliability: best_effort
        durability: volatile
        deadline:
          sec: 0
          nsec: 0
        lifespan:
          sec: 0
          nsec: 0
        liveliness: system_default
        liveliness_lease_duration:
          sec: 0
          nsec: 0
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
    message_count: 2000
  - topic_metadata:
      name: /gaitnet/robot_state
      type: gaitnet_msgs/msg/RobotState
      serialization_format: cdr
      offered_qos_profiles:
      - &id001
        history: keep_last
        depth: 10
        reliability: reliable
        durability: volatile
        deadline:
          sec: 0
          nsec: 0
        lifespan:
          sec: 0
          nsec: 0
        liveliness: system_default
        liveliness_lease_duration:
          sec: 0
          nsec: 0
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_f8c08203aedde8ec4f5541cbcf1dc676fcfce39ca7a7da3af825d71e11607955
    message_count: 2000
  - topic_metadata:
      name: /gaitnet/joint_command
      type: gaitnet_msgs/msg/JointCommand
      serialization_format: cdr
      offered_qos_profiles:
      - *id001
      type_description_hash: RIHS01_d939763b96ed6fe9fb1dc4056285ffad0ea73338360c2f6ef1b7ee85f20c5cd9
    message_count: 2000
  - topic_metadata:
      name: /gaitnet/controller_status
      type: gaitnet_msgs/msg/ControllerStatus
      serialization_format: cdr
      offered_qos_profiles:
      - *id001
      type_description_hash: RIHS01_3c82dc0fcedbaba42b224ab9a029e4f172475180202565ee1e89aea30eb73ea9
    message_count: 101
  - topic_metadata:
      name: /gaitnet/heightmap
      type: gaitnet_msgs/msg/HeightMap
      serialization_format: cdr
      offered_qos_profiles:
      - *id001
      type_description_hash: RIHS01_9378e3bea405c52c4f91868829cc8fb63fbdd3c018312ba85e92ef28445a76c7
    message_count: 51
  - topic_metadata:
      name: /gaitnet/footstep_candidates
      type: gaitnet_msgs/msg/FootstepCandidates
      serialization_format: cdr
      offered_qos_profiles:
      - *id001
      type_description_hash: RIHS01_437f9460077fc1e9c3e004a85016b5aad8184d6cfbfcca21d1333da026bce695
    message_count: 51
  - topic_metadata:
      name: /gaitnet/footstep_action
      type: gaitnet_msgs/msg/FootstepAction
      serialization_format: cdr
      offered_qos_profiles:
      - *id001
      type_description_hash: RIHS01_0a0985cc0bbe5f5cbf100060a9382c1c2f29dfe2d01e9a806d436d1b260ff106
    message_count: 51
  - topic_metadata:
      name: /cmd_vel
      type: geometry_msgs/msg/Twist
      serialization_format: cdr
      offered_qos_profiles:
      - *id001
      type_description_hash: RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a
    message_count: 21
  - topic_metadata:
      name: /joint_states
      type: sensor_msgs/msg/JointState
      serialization_format: cdr
      offered_qos_profiles:
      - *id001
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
    message_count: 201
  - topic_metadata:
      name: /odom
      type: nav_msgs/msg/Odometry
      serialization_format: cdr
      offered_qos_profiles:
      - *id001
      type_description_hash: RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
    message_count: 201
  - topic_metadata:
      name: /diagnostics
      type: diagnostic_msgs/msg/DiagnosticArray
      serialization_format: cdr
      offered_qos_profiles:
      - *id001
      type_description_hash: RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
    message_count: 3
  - topic_metadata:
      name: /gaitnet/terrain_markers
      type: visualization_msgs/msg/MarkerArray
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 1
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 0
          nsec: 0
        lifespan:
          sec: 0
          nsec: 0
        liveliness: system_default
        liveliness_lease_duration:
          sec: 0
          nsec: 0
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf
    message_count: 11
  - topic_metadata:
      name: /gaitnet/planner_markers
      type: visualization_msgs/msg/MarkerArray
      serialization_format: cdr
      offered_qos_profiles:
      - *id001
      type_description_hash: RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf
    message_count: 51
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - sample_all_types_0.mcap
  files:
  - path: sample_all_types_0.mcap
    starting_time:
      nanoseconds_since_epoch: 1000000
    duration:
      nanoseconds: 1999000000
    message_count: 6742
  custom_data: null
  ros_distro: jazzy
