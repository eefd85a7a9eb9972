//! The wire of the swarm: camera frames and typed swarm messages between processes over
//! iceoryx2 shared memory, with no broker and no daemon. Every service name derives from a
//! run id, so two swarms on one machine never see each other.
