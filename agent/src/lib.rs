//! One drone of the swarm as a process: its body (true pose and kinematics), its camera,
//! its perception, and its part in the gossip protocol.
