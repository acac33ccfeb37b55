rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 73737795115
  files:
  - duration:
      nanoseconds: 73737795115
    message_count: 1468
    path: predictions.mcap
    starting_time:
      nanoseconds_since_epoch: 1700000000882344007
  message_count: 1468
  relative_file_paths:
  - predictions.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1700000000882344007
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 734
    topic_metadata:
      name: prediction/mean
      offered_qos_profiles: []
      serialization_format: cdr
      type: nav_msgs/msg/OccupancyGrid
      type_description_hash: 
        RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7
  - message_count: 734
    topic_metadata:
      name: prediction/std
      offered_qos_profiles: []
      serialization_format: cdr
      type: nav_msgs/msg/OccupancyGrid
      type_description_hash: 
        RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7
  version: 9
