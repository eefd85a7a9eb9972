//! The run in ROS 2's terms: its messages ([`msg`]), the topics a run is published on, round by
//! round ([`topics`]), and the rosbag2 file ([`bag`]).

/// The run as a rosbag2 file in MCAP storage.
pub mod bag;
/// The ROS 2 message types, their definitions and hashes, and CDR.
pub mod msg;
/// The topics and the messages of each round.
pub mod topics;
