"""rosbag2 (MCAP storage) bags: writing, tolerant reading, recovery and summaries.

ROS-free: message definitions, type hashes and deserialisation come from the rosbags
typestore (ROS 2 Jazzy); the MCAP container is written and read with the ``mcap`` package.

- :mod:`.writer`   :class:`BagWriter`, a rosbag2 Jazzy bag directory (metadata.yaml v9 + MCAP)
  written in small, time-bounded zstd chunks so a ``kill -9`` loses at most the open chunk.
- :mod:`.reader`   :func:`open_bag`, reads bag directories or bare ``.mcap`` files, keeps every
  complete chunk of a truncated file and reports what is wrong.
- :mod:`.recover`  :func:`recover`, rebuilds summary, Statistics and metadata.yaml.
- :mod:`.info`     :func:`format_info`, the ``ros2 bag info`` style summary.
"""
