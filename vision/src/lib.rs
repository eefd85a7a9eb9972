//! Vision for the swarm: a downward pinhole camera, a renderer of environments
//! (`neighborhood`, `mountains`, `karst`, `image`) with fog and light, and the OpenCV pipeline
//! that estimates the relative position of a drone with respect to its predecessor.
