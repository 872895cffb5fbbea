"""Robot recordings: ROS 1 and ROS 2 bags read and written through `rosbags` (the extra
`.[ros]`).  A bag's two image topics, paired by stamp and rectified by their CameraInfo
(`stereo`: BagStereo, read_pairs), made of the messages' bytes (`images`, `pairing`,
`camera_info`, `topics`); the messages a run writes back (`messages`: DisparityImage,
PointCloud2, depth), and the bags themselves (`bags`: the reader and BagWriter)."""
from __future__ import annotations

from stereo_cli.ros.bags import BagError, BagWriter
from stereo_cli.ros.messages import MessageMaker
from stereo_cli.ros.stereo import BagPair, BagStereo, read_pairs

__all__ = ["BagError", "BagPair", "BagStereo", "BagWriter", "MessageMaker", "read_pairs"]
