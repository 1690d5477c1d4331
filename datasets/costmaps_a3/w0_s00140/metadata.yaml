rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 15000000
  starting_time:
    nanoseconds_since_epoch: 140000001000000
  message_count: 16
  topics_with_message_count:
  - topic_metadata:
      name: /costmap/sample
      type: std_msgs/msg/Float32MultiArray
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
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
      type_description_hash: RIHS01_0599f6f85b4bfca379873a0b4375a0aca022156bd2d7021275d116ed1fa8bfe0
    message_count: 16
  - topic_metadata:
      name: /costmap/discard
      type: std_msgs/msg/Float32MultiArray
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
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
      type_description_hash: RIHS01_0599f6f85b4bfca379873a0b4375a0aca022156bd2d7021275d116ed1fa8bfe0
    message_count: 0
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - w0_s00140_0.mcap
  files:
  - path: w0_s00140_0.mcap
    starting_time:
      nanoseconds_since_epoch: 140000001000000
    duration:
      nanoseconds: 15000000
    message_count: 16
  custom_data: null
  ros_distro: jazzy
